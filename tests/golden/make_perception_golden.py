#!/usr/bin/python3
"""Writes tests/data/perception_golden.json for tests/core/perception_test.cpp.

Run with Debian's interpreter (scikit-learn 1.2.1, numpy, python3-sklearn):
    /usr/bin/python3 tests/golden/make_perception_golden.py

The model (DESIGN §11, core/include/smiled/perception.h):
    f ~ GP(mu0, k),  k = sf^2 Matern52(ARD lengths l),  y_i = f(x_i) + N(0, s_i^2 + sn^2).
In scikit-learn that is GaussianProcessRegressor with
    kernel = ConstantKernel(sf^2) * Matern(length_scale=l, nu=2.5),
    alpha  = s_i^2 + sn^2 (the per-sample noise), normalize_y=False,
fitted on y - mu0 (its prior mean is 0; we add mu0 back to the predicted mean).
predict(return_std=True) returns the *latent* sd at new points: kernel_.diag(X) minus the
explained part; `alpha` is not added (sklearn 1.2 _gpr.py, predict), which is our
PerceptionPrediction::sd. log_marginal_likelihood_value_ is R&W eq. 2.30 with
K + diag(alpha), our log_marginal_likelihood().

1. "fixed": data, theta, posterior mean and sd at 1,000 seeded points (a box slightly
   larger than [0, 1]^3, so some points extrapolate), and the log marginal likelihood.
   optimizer=None: nothing is fitted.

2. "optimum": scikit-learn's own maximum of the likelihood, 20 restarts, same bounds.
   sigma_n and mu0 are not scikit-learn hyperparameters, so the comparison is made honest
   this way:
     - sigma_n is fitted as a WhiteKernel: K(X, X) + noise_level I at the training points
       is exactly our K + sn^2 I (noise_level = sn^2, bounds [1e-12, 4] = sn in
       [1e-6, 2]); alpha = s_i^2 carries the known noise;
     - mu0 is held at mean(y): sklearn fits y - mean(y); our Fit gets
       PerceptionFitOptions::fixed_mean = mean(y), so both maximise the same function of
       (l, sf, sn) over the same box: l in [0.02, 10], sf^2 in [1e-6, 100] (sf in
       [1e-3, 10]), sn^2 in [1e-12, 4].
   The test requires our LML >= sklearn's optimum - 1e-6 there, and also for our free-mu0
   fit (a larger space, so it may only do better). It also re-evaluates our LML at
   sklearn's optimum theta and checks it equals sklearn's value (the mapping above).

The output is deterministic (fixed seeds) and committed, so the C++ tests need no Python.
"""
import json
import os

import numpy as np
import sklearn
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "data",
                   "perception_golden.json")


def truth(x):
    """A smooth rating surface with length scales well inside the fit's bounds."""
    return (2.5 + 1.0 * np.sin(4.0 * x[:, 0]) + 0.8 * np.cos(3.0 * x[:, 1])
            - 2.0 * (x[:, 2] - 0.4) ** 2 + 0.5 * x[:, 0] * x[:, 1])


def survey(rng):
    """The 4x4x4 stimulus grid of DESIGN §2 scaled to [0, 1]^3, plus 40 random faces."""
    g = np.arange(4) / 3.0
    grid = np.array([[a, b, c] for a in g for b in g for c in g])
    x = np.vstack([grid, rng.uniform(0.0, 1.0, size=(40, 3))])
    se = rng.uniform(0.05, 0.4, size=x.shape[0])
    y = truth(x) + se * rng.standard_normal(x.shape[0])
    return x, y, se


def main():
    rng = np.random.RandomState(20261218)
    x, y, se = survey(rng)

    theta = {"length_scales": [0.35, 0.6, 0.9], "signal_sd": 0.8, "noise_sd": 0.05,
             "mean": 2.5}
    kernel = (ConstantKernel(theta["signal_sd"] ** 2, constant_value_bounds="fixed")
              * Matern(length_scale=theta["length_scales"], length_scale_bounds="fixed",
                       nu=2.5))
    gp = GaussianProcessRegressor(kernel=kernel, alpha=se ** 2 + theta["noise_sd"] ** 2,
                                  optimizer=None, normalize_y=False)
    gp.fit(x, y - theta["mean"])
    points = rng.uniform(-0.1, 1.1, size=(1000, 3))
    mean, sd = gp.predict(points, return_std=True)
    mean = mean + theta["mean"]

    fixed_mean = float(np.mean(y))
    kernel_opt = (ConstantKernel(1.0, constant_value_bounds=(1e-6, 100.0))
                  * Matern(length_scale=[0.5, 0.5, 0.5], length_scale_bounds=(0.02, 10.0),
                           nu=2.5)
                  + WhiteKernel(noise_level=0.01, noise_level_bounds=(1e-12, 4.0)))
    gp_opt = GaussianProcessRegressor(kernel=kernel_opt, alpha=se ** 2, normalize_y=False,
                                      n_restarts_optimizer=20, random_state=0)
    gp_opt.fit(x, y - fixed_mean)
    k = gp_opt.kernel_
    opt_theta = {"length_scales": [float(v) for v in np.atleast_1d(k.k1.k2.length_scale)],
                 "signal_sd": float(np.sqrt(k.k1.k1.constant_value)),
                 "noise_sd": float(np.sqrt(k.k2.noise_level)),
                 "mean": fixed_mean}

    out = {
        "generator": "tests/golden/make_perception_golden.py, scikit-learn " +
                     sklearn.__version__,
        "x": x.tolist(), "y": y.tolist(), "se": se.tolist(),
        "fixed": {"theta": theta, "points": points.tolist(), "mean": mean.tolist(),
                  "sd": sd.tolist(),
                  "log_marginal_likelihood": float(gp.log_marginal_likelihood_value_)},
        "optimum": {"restarts": 20, "fixed_mean": fixed_mean, "theta": opt_theta,
                    "kernel": str(k),
                    "log_marginal_likelihood": float(gp_opt.log_marginal_likelihood_value_)},
    }
    with open(OUT, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")
    print("wrote", os.path.normpath(OUT), "fixed lml", out["fixed"]["log_marginal_likelihood"],
          "optimum", str(k), out["optimum"]["log_marginal_likelihood"])


if __name__ == "__main__":
    main()
