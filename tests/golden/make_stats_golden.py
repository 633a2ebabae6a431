#!/usr/bin/python3
"""Writes the SciPy/numpy golden fixtures for tests/core/stats_test.cpp.

Run with Debian's interpreter (SciPy 1.10.1, numpy):
    /usr/bin/python3 tests/golden/make_stats_golden.py
It writes, under tests/data/:
  stats_aggregates.json          numpy mean / var(ddof=1) / sd / se of random samples
  stats_suppression.json         numpy percentile (default 'linear') quartiles and se fences
  stats_anova.json               scipy.stats.f_oneway, scipy.stats.tukey_hsd, and Welch's
                                 ANOVA / Games-Howell written out from their formulas (SciPy
                                 1.10 has neither) with scipy.stats.f / studentized_range
  stats_studentized_range.json   scipy.stats.studentized_range cdf and sf on a (q, k, df) grid

The output is deterministic (fixed seeds) and committed, so the C++ tests need no Python.
"""
import json
import math
from fractions import Fraction
import os
import sys

import numpy as np
import scipy
from scipy import stats

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "data")


def dump(name, payload):
    payload = dict(payload)
    payload["generator"] = "tests/golden/make_stats_golden.py"
    payload["scipy_version"] = scipy.__version__
    payload["numpy_version"] = np.__version__
    path = os.path.join(OUT, name)
    with open(path, "w") as f:
        json.dump(payload, f, indent=1, allow_nan=False)
        f.write("\n")
    print("wrote", os.path.normpath(path))


def fl(x):
    """A JSON-safe float: +/-inf and nan become strings."""
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


# --- aggregates -------------------------------------------------------------------------
def make_aggregates():
    rng = np.random.default_rng(20240301)
    cases = []
    for i in range(40):
        n = int(rng.integers(2, 200))
        kind = i % 4
        if kind == 0:
            x = rng.normal(rng.uniform(-5, 5), rng.uniform(0.01, 3), n)
        elif kind == 1:
            x = rng.integers(1, 8, n).astype(float)  # Likert ratings
        elif kind == 2:
            x = 1e6 + rng.normal(0, 1e-3, n)  # large offset, tiny spread
        else:
            x = rng.exponential(2.0, n)
        cases.append({"values": [float(v) for v in x], "n": n, "mean": float(np.mean(x)),
                      "var": float(np.var(x, ddof=1)), "sd": float(np.std(x, ddof=1)),
                      "se": float(np.std(x, ddof=1) / math.sqrt(n))})
    dump("stats_aggregates.json", {"cases": cases})


# --- suppression ------------------------------------------------------------------------
def make_suppression():
    rng = np.random.default_rng(20240302)
    percentiles = []
    for i in range(30):
        m = int(rng.integers(1, 40))
        x = np.sort(rng.gamma(2.0, 0.1, m))
        if i % 5 == 0:
            x = np.sort(np.round(x, 1))  # ties
        ps = [0.0, 10.0, 25.0, 50.0, 75.0, 90.0, 100.0, 33.3]
        percentiles.append({"values": [float(v) for v in x], "p": ps,
                            "expect": [float(np.percentile(x, p)) for p in ps]})
    cases = []
    for i in range(30):
        m = int(rng.integers(1, 80))
        n = rng.integers(1, 40, m)
        se = rng.gamma(3.0, 0.05, m)
        # a few heavy outliers
        for j in rng.choice(m, size=min(m, int(rng.integers(0, 4))), replace=False):
            se[j] *= rng.uniform(2, 6)
        min_resp = [5, 2, 10][i % 3]
        mult = [1.5, 1.5, 3.0, 1.0][i % 4]
        live = n >= min_resp
        if live.any():
            q1 = float(np.percentile(se[live], 25))
            q3 = float(np.percentile(se[live], 75))
            fence = q3 + mult * (q3 - q1)
        else:
            q1 = q3 = fence = None
        status = []
        for j in range(m):
            if not live[j]:
                status.append("pending")
            elif se[j] > fence:
                status.append("excluded")
            else:
                status.append("used")
        cases.append({"n": [int(v) for v in n], "se": [float(v) for v in se],
                      "min_responses": min_resp, "fence_multiplier": mult,
                      "q1": q1, "q3": q3, "fence": fence, "status": status})
    dump("stats_suppression.json", {"percentiles": percentiles, "cases": cases})


# --- ANOVA and post-hoc -----------------------------------------------------------------
def classic_table(groups):
    """f_oneway, with the sums of squares computed exactly in rational arithmetic.

    f_oneway forms SS_within as SS_total - SS_between from raw sums, which loses digits
    when the data sit on a large offset (1e-7 relative on `large_offset`). Where its F
    disagrees with the exact F by more than 1e-11 relative, the fixture uses the exact F and
    scipy.stats.f.sf(F) instead, and says so in `reference`.
    """
    fr = [[Fraction(float(v)) for v in g] for g in groups]
    allx = [v for g in fr for v in g]
    k = len(groups)
    n = len(allx)
    grand = sum(allx) / n
    means = [sum(g) / len(g) for g in fr]
    ssb = sum(len(g) * (m - grand) ** 2 for g, m in zip(fr, means))
    ssw = sum(sum((v - m) ** 2 for v in g) for g, m in zip(fr, means))
    f_exact = float((ssb / (k - 1)) / (ssw / (n - k)))
    res = stats.f_oneway(*groups)
    if abs(f_exact - res.statistic) <= 1e-11 * abs(f_exact):
        f, p, ref = float(res.statistic), float(res.pvalue), "scipy.stats.f_oneway"
    else:
        f, p = f_exact, float(stats.f.sf(f_exact, k - 1, n - k))
        ref = "exact SS + scipy.stats.f.sf (f_oneway F=%r is off by %.1e relative)" % (
            float(res.statistic), abs(res.statistic - f_exact) / f_exact)
    return {"ss_between": float(ssb), "ss_within": float(ssw), "df_between": k - 1,
            "df_within": n - k, "ms_between": float(ssb / (k - 1)),
            "ms_within": float(ssw / (n - k)), "f": f, "p": p, "reference": ref}


def exact_moments(groups):
    """Group sizes, means and ddof=1 variances in rational arithmetic, as floats.

    numpy's means carry 1e-10 absolute error at magnitude 1e6, i.e. 1e-7 relative in a
    difference of 1e-3 (the `large_offset` case); references built from these do not.
    """
    n, m, v = [], [], []
    for g in groups:
        fr = [Fraction(float(x)) for x in g]
        mean = sum(fr) / len(fr)
        n.append(float(len(fr)))
        m.append(mean)
        v.append(sum((x - mean) ** 2 for x in fr) / (len(fr) - 1) if len(fr) > 1 else None)
    return np.array(n), m, v


def welch_table(groups):
    """Welch (1951) heteroscedastic one-way ANOVA (exact moments, float thereafter)."""
    k = len(groups)
    n, mfr, vfr = exact_moments(groups)
    if (n < 2).any() or any(v == 0 for v in vfr):
        return None
    w = [Fraction(int(ni)) / vi for ni, vi in zip(n, vfr)]
    big_w = sum(w)
    mw = sum(wi * mi for wi, mi in zip(w, mfr)) / big_w
    a = float(sum(wi * (mi - mw) ** 2 for wi, mi in zip(w, mfr)) / (k - 1))
    tmp = float(sum((1 - wi / big_w) ** 2 / (int(ni) - 1) for wi, ni in zip(w, n)))
    b = 1 + 2 * (k - 2) / (k * k - 1) * tmp
    f = a / b
    df2 = (k * k - 1) / (3 * tmp)
    return {"f": float(f), "df_between": k - 1, "df_within": float(df2),
            "p": float(stats.f.sf(f, k - 1, df2))}


def tukey_table(groups):
    k = len(groups)
    n, mfr, _ = exact_moments(groups)
    df = int(n.sum()) - k
    ssw = sum(sum((Fraction(float(x)) - mm) ** 2 for x in g) for g, mm in zip(groups, mfr))
    mse = float(ssw / df)
    res = stats.tukey_hsd(*groups) if (n >= 2).all() else None
    pairs = []
    sources = set()
    for i in range(k):
        for j in range(i + 1, k):
            diff = float(mfr[i] - mfr[j])
            se = math.sqrt(mse / 2 * (1 / n[i] + 1 / n[j]))
            q = abs(diff) / se
            if res is not None and abs(res.statistic[i, j] - diff) <= 1e-11 * abs(diff):
                p = res.pvalue[i, j]
                sources.add("scipy.stats.tukey_hsd")
            else:
                # tukey_hsd refuses groups of one (Tukey-Kramer is still defined, df = N - k
                # > 0), and loses digits on large offsets: use the formula tukey_hsd uses,
                # with exact means and scipy.stats.studentized_range.sf.
                p = stats.studentized_range.sf(q, k, df)
                sources.add("exact means + scipy.stats.studentized_range.sf")
            pairs.append({"a": i, "b": j, "diff": diff, "q": float(q), "p": float(p)})
    return {"df": df, "mse": mse, "source": sorted(sources), "pairs": pairs}


def games_howell_table(groups):
    k = len(groups)
    n, mfr, vfr = exact_moments(groups)
    if (n < 2).any() or any(v == 0 for v in vfr):
        return None
    pairs = []
    for i in range(k):
        for j in range(i + 1, k):
            a, b = float(vfr[i]) / n[i], float(vfr[j]) / n[j]
            diff = float(mfr[i] - mfr[j])
            se = math.sqrt((a + b) / 2)
            q = abs(diff) / se
            df = (a + b) ** 2 / (a * a / (n[i] - 1) + b * b / (n[j] - 1))
            pairs.append({"a": i, "b": j, "diff": diff, "q": float(q),
                          "df": float(df), "p": float(stats.studentized_range.sf(q, k, df))})
    return {"pairs": pairs}


def anova_case(name, groups):
    groups = [np.asarray(g, float) for g in groups]
    return {"name": name, "groups": [[float(v) for v in g] for g in groups],
            "classic": classic_table(groups), "welch": welch_table(groups),
            "tukey": tukey_table(groups), "games_howell": games_howell_table(groups)}


def make_anova():
    rng = np.random.default_rng(20240303)
    cases = []
    for i in range(36):
        k = int(rng.integers(2, 9))
        groups = []
        for g in range(k):
            size = int(rng.integers(2, 30))
            groups.append(rng.normal(rng.uniform(0, 2.5), rng.uniform(0.2, 2.0), size))
        cases.append(anova_case("random_%02d" % i, groups))
    # Face-mean-like data: means of 5..40 Likert ratings, cut into bins.
    for i in range(6):
        nf = int(rng.integers(12, 60))
        means = np.sort([np.mean(rng.integers(1, 8, int(rng.integers(5, 40))))
                         for _ in range(nf)])
        k = int(rng.integers(2, 5))
        cases.append(anova_case("face_means_%d" % i, np.array_split(means, k)))
    cases.append(anova_case("two_groups", [[1.0, 2.0, 3.0, 4.0], [2.5, 3.5, 4.5]]))
    cases.append(anova_case("singleton_groups", [[1.0], [2.0, 2.5, 1.5], [4.0], [3.0, 3.3]]))
    cases.append(anova_case("large_offset", [1e6 + rng.normal(0, 1e-3, 8),
                                             1e6 + 5e-4 + rng.normal(0, 1e-3, 11),
                                             1e6 + 2e-3 + rng.normal(0, 1e-3, 6)]))
    cases.append(anova_case("integer_ties", [[1, 1, 2, 2, 2], [2, 3, 3, 3, 3, 4], [4, 4, 5, 5]]))
    cases.append(anova_case("no_effect", [[1, 2, 3, 4, 5], [1, 2, 3, 4, 5], [5, 4, 3, 2, 1]]))
    cases.append(anova_case("twenty_groups",
                            [rng.normal(0.1 * g, 1.0, int(rng.integers(3, 12))) for g in range(20)]))
    cases.append(anova_case("well_separated",
                            [rng.normal(mu, 0.5, 10) for mu in (0.0, 1.5, 3.0, 4.5)]))
    cases.append(anova_case("very_unequal_variance",
                            [rng.normal(0, 0.05, 15), rng.normal(0.3, 3.0, 6),
                             rng.normal(1.0, 0.5, 25)]))
    dump("stats_anova.json", {"cases": cases})


# --- studentized range ------------------------------------------------------------------
def large_df_cdf(q, k, df, nodes=80):
    """P(Q < q) for a large finite df as a 1-D integral over s = S/sigma of SciPy's
    infinite-df cdf: int f_df(s) W_k(q s) ds, Gauss-Legendre on 1 +/- 12 sd(s).

    SciPy's own finite-df cdf is a 2-D nquad that loses accuracy at large df (at df = 99999
    it returns 2.2e-12 for q=0.2, k=10, whose true value is 4.07e-10), and at df >= 100000
    it switches to the infinite-df formula; this reference has neither problem.
    """
    sd = 1.0 / math.sqrt(2.0 * df)
    lo, hi = max(0.0, 1.0 - 12 * sd), 1.0 + 12 * sd
    x, w = np.polynomial.legendre.leggauss(nodes)
    s = 0.5 * (hi - lo) * x + 0.5 * (hi + lo)
    dens = stats.chi.pdf(s * math.sqrt(df), df) * math.sqrt(df)
    inner = np.array([stats.studentized_range.cdf(q * si, k, 1e7) for si in s])
    # Normalised by the same rule's integral of the density: scipy's chi.pdf at df ~ 1e5
    # carries ~1e-10 relative error from its log-gamma terms, which this cancels.
    return float(np.sum(w * dens * inner) / np.sum(w * dens))


def make_studentized_range():
    qs = [0.05, 0.5, 1.0, 2.0, 3.0, 3.5, 4.0, 5.0, 6.0, 8.0, 10.0, 15.0, 20.0]
    ks = [2, 3, 4, 6, 10, 20]
    dfs = [1, 2, 3, 4.5, 7, 10, 20, 50, 100, 1000, 10000, 99999, 1000000, "inf"]
    points = []
    for df in dfs:
        for k in ks:
            for q in qs:
                if df == "inf":
                    # SciPy uses its infinite-df integral for df >= 100000; 1e7 asks for it.
                    cdf = float(stats.studentized_range.cdf(q, k, 1e7))
                    sf = float(stats.studentized_range.sf(q, k, 1e7))
                    ref = "scipy.stats.studentized_range (df >= 1e5: infinite-df form)"
                elif df >= 50000:
                    cdf = large_df_cdf(q, k, df)
                    sf = 1.0 - cdf
                    ref = "quadrature over s of scipy.stats.studentized_range(df=inf).cdf"
                else:
                    cdf = float(stats.studentized_range.cdf(q, k, df))
                    sf = float(stats.studentized_range.sf(q, k, df))
                    ref = "scipy.stats.studentized_range"
                points.append({"q": q, "k": k, "df": df, "cdf": cdf, "sf": sf,
                               "reference": ref})
    dump("stats_studentized_range.json", {"points": points})


if __name__ == "__main__":
    os.makedirs(OUT, exist_ok=True)
    which = sys.argv[1:] or ["aggregates", "suppression", "anova", "studentized_range"]
    for w in which:
        globals()["make_" + w]()
