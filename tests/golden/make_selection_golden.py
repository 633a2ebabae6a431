#!/usr/bin/python3
"""Writes tests/data/selection_golden.json for tests/core/selection_test.cpp (issue 19).

An independent NumPy re-implementation of the selection-aware tests of
core/include/smiled/selection_test.h:
  - the optimal k-partition by the textbook O(k n^2) dynamic programme (not the C++
    divide-and-conquer one), checked against brute force on the small cases;
  - F_se = [SS_between / (k - 1)] / mean(se^2);
  - z_c^2 = (m_{c+1} - m_c)^2 / (V_c + V_{c+1}), V_g = sum se_i^2 / n_g^2; T = min_c z_c^2;
  - the one-mean null (se_i z_i) for the ANOVA, the (k-1)-level null (centre_i = mean of
    face i's bin in the optimal (k-1)-partition, + se_i z_i) for the adjacent pairs;
  - p = (1 + #{T_sim >= T_obs}) / (1 + B).
The null samples are drawn here with NumPy's own generator and written into the JSON; the
C++ test feeds them to SelectionTestWithSamples, so both sides see the same draws.

Run with Debian's interpreter: /usr/bin/python3 tests/golden/make_selection_golden.py
Deterministic (fixed seeds); the output is committed.
"""
import itertools
import json
import os

import numpy as np
import scipy

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "data",
                   "selection_golden.json")


def ss(x):
    return float(np.sum((x - np.mean(x)) ** 2)) if len(x) else 0.0


def partition(x, k):
    """Optimal k-partition of sorted x: cluster starts (k+1 entries). Ties: smallest start."""
    n = len(x)
    cost = np.full((n, n), np.inf)
    for j in range(n):
        for i in range(j, n):
            cost[j, i] = ss(x[j:i + 1])
    d = np.full((k, n), np.inf)
    arg = np.zeros((k, n), dtype=int)
    d[0] = cost[0]
    for q in range(1, k):
        for i in range(q, n):
            best, best_j = np.inf, q
            for j in range(q, i + 1):
                c = d[q - 1, j - 1] + cost[j, i]
                if c < best:
                    best, best_j = c, j
            d[q, i], arg[q, i] = best, best_j
    begin = [0] * (k + 1)
    begin[k] = n
    i = n - 1
    for q in range(k - 1, 0, -1):
        begin[q] = int(arg[q, i])
        i = begin[q] - 1
    return begin


def brute(x, k):
    n = len(x)
    best = None
    for cuts in itertools.combinations(range(1, n), k - 1):
        b = [0, *cuts, n]
        w = sum(ss(x[b[c]:b[c + 1]]) for c in range(k))
        if best is None or w < best:
            best = w
    return best


def separation(x, se, begin):
    k = len(begin) - 1
    var = se ** 2
    within = sum(ss(x[begin[c]:begin[c + 1]]) for c in range(k))
    f_se = (ss(x) - within) / (k - 1) / np.mean(var)
    means = [np.mean(x[begin[c]:begin[c + 1]]) for c in range(k)]
    vm = [np.sum(var[begin[c]:begin[c + 1]]) / (begin[c + 1] - begin[c]) ** 2 for c in range(k)]
    z2 = [(means[c + 1] - means[c]) ** 2 / (vm[c] + vm[c + 1]) for c in range(k - 1)]
    return float(f_se), [float(z) for z in z2]


def sample_stats(sample, se, k):
    order = np.argsort(sample, kind="stable")
    x, s = sample[order], se[order]
    f_se, z2 = separation(x, s, partition(x, k))
    return f_se, min(z2)


def mc_p(obs, sims):
    exceed = int(np.sum(np.asarray(sims) >= obs))
    return exceed, (1 + exceed) / (1 + len(sims))


def min_rel_gap(obs, sims):
    return float(np.min(np.abs(np.asarray(sims) - obs)) / abs(obs))


def case(name, means, se, k, draws, seed):
    order = np.argsort(means, kind="stable")
    x, s = means[order], se[order]
    begin = partition(x, k)
    if len(x) <= 12:
        w = sum(ss(x[begin[c]:begin[c + 1]]) for c in range(k))
        assert abs(w - brute(x, k)) <= 1e-12 * max(1.0, w)
    f_obs, z2_obs = separation(x, s, begin)
    rng = np.random.default_rng(seed)
    anova_samples = [s * rng.standard_normal(len(x)) for _ in range(draws)]
    lv = partition(x, k - 1)
    centres = np.empty(len(x))
    for c in range(k - 1):
        centres[lv[c]:lv[c + 1]] = np.mean(x[lv[c]:lv[c + 1]])
    adjacent_samples = [centres + s * rng.standard_normal(len(x)) for _ in range(draws)]
    anova_null = [sample_stats(z, s, k)[0] for z in anova_samples]
    adjacent_null = [sample_stats(z, s, k)[1] for z in adjacent_samples]
    exceed_a, p_a = mc_p(f_obs, anova_null)
    pairs = []
    gaps = [min_rel_gap(f_obs, anova_null)]
    for z in z2_obs:
        e, p = mc_p(z, adjacent_null)
        pairs.append({"z2": z, "exceed": e, "p": p})
        gaps.append(min_rel_gap(z, adjacent_null))
    # The p-values are checked exactly: no simulated statistic may sit within rounding of
    # an observed one.
    assert min(gaps) > 1e-9, (name, min(gaps))
    print(f"{name}: k={k} n={len(x)} B={draws} p_anova={p_a:.4g} "
          f"p_adjacent={[round(p['p'], 4) for p in pairs]} min gap {min(gaps):.2g}")
    return {
        "name": name,
        "k": k,
        "sorted_means": [float(v) for v in x],
        "se": [float(v) for v in s],
        "begin": begin,
        "null_centres": [float(v) for v in centres],
        "anova_samples": [[float(v) for v in z] for z in anova_samples],
        "adjacent_samples": [[float(v) for v in z] for z in adjacent_samples],
        "f_se": f_obs,
        "anova_null": anova_null,
        "anova_exceed": exceed_a,
        "anova_p": p_a,
        "adjacent_null": adjacent_null,
        "adjacent": pairs,
    }


def main():
    rng = np.random.default_rng(19)
    cases = []
    # Three loose clumps of face means, unequal se: every p in the middle of its range.
    m = np.concatenate([3.0 + 0.5 * rng.standard_normal(10), 4.0 + 0.5 * rng.standard_normal(10),
                        4.6 + 0.5 * rng.standard_normal(10)])
    se = 0.25 + 0.2 * rng.random(30)
    cases.append(case("loose_clumps_k3", m, se, 3, 99, 1901))
    # Two clear clusters tested at k = 2 (tiny p) and at k = 3 (a split cluster: large p).
    m = np.concatenate([2.5 + 0.3 * rng.standard_normal(12), 5.5 + 0.3 * rng.standard_normal(12)])
    se = np.full(24, 0.3) + 0.05 * rng.random(24)
    cases.append(case("two_clusters_k2", m, se, 2, 99, 1902))
    cases.append(case("two_clusters_k3", m, se, 3, 99, 1903))
    # Pure noise, small: brute-force-checked partitions, k = 4.
    m = 4.0 + 0.4 * rng.standard_normal(12)
    se = np.full(12, 0.4)
    cases.append(case("noise_k4", m, se, 4, 99, 1904))
    payload = {"generator": "tests/golden/make_selection_golden.py",
               "numpy_version": np.__version__, "scipy_version": scipy.__version__,
               "cases": cases}
    with open(OUT, "w") as f:
        json.dump(payload, f, indent=None, allow_nan=False)
        f.write("\n")
    print("wrote", os.path.normpath(OUT))


if __name__ == "__main__":
    main()
