#!/usr/bin/python3
"""Golden fixtures for the blendshape solve (DESIGN §5), from SciPy.

Writes
  tests/data/solver_synthetic_rig.json  a small synthetic compact rig (made up here)
  tests/data/solver_golden.json         problems and SciPy's best cost per problem

Each problem is: minimise 0.5 * sum_i (w_i (f_i(X(z)) - t_i) / s_i)^2 over the box [0, 1]
(the solver's "cost" with lambda = 0), solved with
scipy.optimize.least_squares(method='trf', bounds=(0, 1)) from several starts; the best
cost is stored. The C++ test requires our cost <= SciPy's + 1e-9.

If ../shared/rigs/facecap.rig.json is readable (or $SMILED_RIGS_DIR is set), facecap
problems are added too, storing only targets and costs: the shared rig's data are NOT
copied into the repository.

Run:  /usr/bin/python3 tests/golden/make_solver_golden.py      (SciPy 1.10.1)
"""
import json
import math
import os
import sys

import numpy as np
import scipy
from scipy.optimize import least_squares

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.normpath(os.path.join(HERE, "..", "data"))
SCALE = np.array([24.0, 0.18, 0.24])  # the default feature scale (solver.h)
REQUIRED = ["upper_lip", "lower_lip", "mouth_corner_left", "pupil_left", "pupil_right"]


def features(p, up=np.array([0.0, 1.0, 0.0])):
    """DESIGN §2 features of the five points (dict name -> 3-vector)."""
    u, l, c, pl, pr = (p[n] for n in REQUIRED)
    up = up / np.linalg.norm(up)
    line = pl - pr
    ipd = np.linalg.norm(line)
    x = line / ipd
    y = up - np.dot(up, x) * x
    y = y / np.linalg.norm(y)
    m = 0.5 * (u + l)
    v = c - m
    d = u - l
    angle = math.degrees(math.atan2(np.dot(v, y), np.dot(v, x)))
    ext = math.hypot(np.dot(v, x), np.dot(v, y)) / ipd
    dental = math.hypot(np.dot(d, x), np.dot(d, y)) / ipd
    return np.array([angle, ext, dental])


class Problem:
    """X(w) for the variables of a solve: a subset of shapes, tied pairs summed."""

    def __init__(self, rig, subset=None, symmetric=()):
        self.rig = rig
        self.up = np.array(rig.get("up", [0.0, 1.0, 0.0]), dtype=float)
        self.neutral = {n: np.array(rig["control_points"][n], dtype=float) for n in REQUIRED}
        names = [b["name"] for b in rig["blendshapes"]]
        subset = subset or names
        partner = {}
        for a, b in symmetric:
            partner[a] = b
            partner[b] = a
        self.variables = []  # list of lists of shape names
        seen = {}
        for n in names:
            if n not in subset:
                continue
            if n in partner and partner[n] in seen:
                self.variables[seen[partner[n]]].append(n)
                seen[n] = seen[partner[n]]
            else:
                seen[n] = len(self.variables)
                self.variables.append([n])
        self.var_of = seen
        by_name = {b["name"]: b for b in rig["blendshapes"]}
        self.deltas = []
        for members in self.variables:
            d = {n: np.zeros(3) for n in REQUIRED}
            for m in members:
                for n in REQUIRED:
                    d[n] = d[n] + np.array(by_name[m]["deltas"].get(n, [0, 0, 0]), dtype=float)
            self.deltas.append(d)
        self.correctives = []
        for c in rig.get("correctives", []):
            a, b = c["shapes"]
            if a in seen and b in seen:
                self.correctives.append(
                    (seen[a], seen[b],
                     {n: np.array(c["deltas"].get(n, [0, 0, 0]), dtype=float) for n in REQUIRED}))

    def points(self, z):
        p = {n: self.neutral[n].copy() for n in REQUIRED}
        for j, d in enumerate(self.deltas):
            for n in REQUIRED:
                p[n] += z[j] * d[n]
        for a, b, d in self.correctives:
            for n in REQUIRED:
                p[n] += z[a] * z[b] * d[n]
        return p

    def features(self, z):
        return features(self.points(z), self.up)

    def residuals(self, z, target):
        return (self.features(z) - target) / SCALE


def best_scipy_cost(problem, target, starts):
    best = math.inf
    for x0 in starts:
        x0 = np.clip(x0, 1e-9, 1 - 1e-9)  # trf wants a strictly feasible start
        try:
            r = least_squares(problem.residuals, x0, args=(target,), method="trf",
                              bounds=(0.0, 1.0), jac="3-point", x_scale="jac",
                              ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=20000)
        except ValueError:
            continue
        best = min(best, float(r.cost))
    return best


def make_problems(problem, rng, reachable, unreachable, target_box):
    k = len(problem.variables)
    starts = [np.full(k, 0.5), np.zeros(k), np.ones(k)] + [rng.uniform(0, 1, k) for _ in range(5)]
    out = []
    for i in range(reachable + unreachable):
        if i < reachable:
            target = problem.features(rng.uniform(0, 1, k))
        else:
            lo, hi = target_box
            target = rng.uniform(lo, hi)
        cost = best_scipy_cost(problem, target, starts)
        out.append({"target": [float(v) for v in target], "scipy_cost": cost,
                    "reachable_by_construction": i < reachable})
    return out


def synthetic_rig():
    """A made-up face: six control points, nine shapes (one moves a pupil), a corrective."""
    z3 = [0.0, 0.0, 0.0]

    def shape(name, **deltas):
        full = {n: deltas.get(n, z3) for n in
                ["upper_lip", "lower_lip", "mouth_corner_left", "mouth_corner_right",
                 "pupil_left", "pupil_right"]}
        return {"name": name, "source_name": name, "deltas": full}

    return {
        "name": "synthetic",
        "units": "cm",
        "up": [0.0, 1.0, 0.05],
        "control_points": {
            "upper_lip": [0.0, -4.3, 6.0],
            "lower_lip": [0.0, -4.35, 6.0],
            "mouth_corner_left": [2.3, -4.4, 4.8],
            "mouth_corner_right": [-2.3, -4.4, 4.8],
            "pupil_left": [3.3, 2.6, 4.2],
            "pupil_right": [-3.3, 2.6, 4.2],
        },
        "blendshapes": [
            shape("mouthSmileLeft", mouth_corner_left=[0.86, 0.92, -1.58]),
            shape("mouthSmileRight", mouth_corner_right=[-0.86, 0.92, -1.58]),
            shape("jawOpen", lower_lip=[0.0, -4.1, -2.0], upper_lip=[0.0, 0.07, 0.0],
                  mouth_corner_left=[-0.55, -1.21, -0.47], mouth_corner_right=[0.55, -1.21, -0.47]),
            shape("mouthUpperUpLeft", upper_lip=[0.0, 0.42, 0.1]),
            shape("mouthLowerDownLeft", lower_lip=[0.0, -0.5, 0.1]),
            shape("mouthStretchLeft", mouth_corner_left=[0.61, -0.60, -1.21]),
            shape("mouthFrownLeft", mouth_corner_left=[0.1, -0.9, 0.0]),
            shape("mouthPucker", mouth_corner_left=[-0.7, 0.0, 0.5], upper_lip=[0, 0.05, 0.6],
                  lower_lip=[0, -0.05, 0.6]),
            shape("eyeShiftLeft", pupil_left=[0.3, 0.1, -0.2]),
        ],
        "correctives": [
            {"name": "jawOpen+mouthSmileLeft", "shapes": ["jawOpen", "mouthSmileLeft"],
             "deltas": {"mouth_corner_left": [0.2, 0.5, 0.1]}},
        ],
    }


def main():
    rng = np.random.default_rng(20240517)
    rig = synthetic_rig()
    with open(os.path.join(DATA, "solver_synthetic_rig.json"), "w") as f:
        json.dump(rig, f, indent=1)
        f.write("\n")
    golden = {
        "generator": "tests/golden/make_solver_golden.py",
        "scipy_version": scipy.__version__,
        "method": "least_squares(method='trf', bounds=(0, 1), jac='3-point', best of 8 starts)",
        "feature_scale": SCALE.tolist(),
        "synthetic": [],
    }
    configs = [
        {"name": "all", "blendshapes": [], "symmetric": []},
        {"name": "smile_pair", "blendshapes": ["mouthSmileLeft", "mouthSmileRight", "jawOpen",
                                               "mouthUpperUpLeft", "mouthStretchLeft"],
         "symmetric": [["mouthSmileLeft", "mouthSmileRight"]]},
    ]
    for cfg in configs:
        problem = Problem(rig, cfg["blendshapes"] or None, cfg["symmetric"])
        cfg = dict(cfg)
        cfg["problems"] = make_problems(problem, rng, 12, 12,
                                        (np.array([-40.0, 0.1, 0.0]), np.array([60.0, 0.9, 1.2])))
        golden["synthetic"].append(cfg)

    rigs = os.environ.get("SMILED_RIGS_DIR", os.path.join(HERE, "..", "..", "..", "shared", "rigs"))
    facecap_path = os.path.join(rigs, "facecap.rig.json")
    if os.path.exists(facecap_path):
        with open(facecap_path) as f:
            facecap = json.load(f)
        subset = ["jawOpen", "mouthSmileLeft", "mouthSmileRight", "mouthFrownLeft",
                  "mouthFrownRight", "mouthStretchLeft", "mouthStretchRight", "mouthUpperUpLeft",
                  "mouthUpperUpRight", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthPucker"]
        problem = Problem(facecap, subset)
        golden["facecap"] = {
            "note": "targets and SciPy costs only; the rig is read from ../shared/rigs",
            "blendshapes": subset,
            "feature_scale": SCALE.tolist(),
            "problems": make_problems(problem, rng, 8, 8,
                                      (np.array([-30.0, 0.2, 0.0]), np.array([50.0, 0.7, 0.9]))),
        }
    else:
        print("facecap.rig.json not found; facecap problems skipped", file=sys.stderr)

    with open(os.path.join(DATA, "solver_golden.json"), "w") as f:
        json.dump(golden, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
