// Tests of the perception model (DESIGN §11, smiled/perception.h): the posterior at fixed
// hyperparameters against a dense oracle and scikit-learn goldens (tests/data, written by
// tests/golden/make_perception_golden.py), the likelihood gradient against finite
// differences, the fit (determinism, recovery, scikit-learn's optimum), closed-form
// leave-one-out against refits, level boundaries and confidence, and bad input.
//
// Eigen's malloc guard must be on in this translation unit (and is in perception.cpp).
#define EIGEN_RUNTIME_NO_MALLOC
#include <Eigen/Core>
#include <Eigen/Dense>

#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "smiled/perception.h"
#include "smiled/random.h"

namespace smiled {
namespace {

using Json = nlohmann::json;

// A smooth synthetic survey on [0, 1]^3: the 4×4×4 grid plus `extra` random faces, ratings
// from a smooth function plus N(0, se²) noise (se in [0.05, 0.4]), seeded.
double Truth(const double* x) {
  return 2.0 + 1.5 * x[0] + 0.8 * std::sin(3.0 * x[1]) - 2.0 * (x[2] - 0.4) * (x[2] - 0.4);
}

double Normal(Rng& rng) {
  // Box–Muller from two uniforms (platform independent, unlike std::normal_distribution).
  const double u1 = 1.0 - Uniform01(rng), u2 = Uniform01(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

PerceptionData Survey(int extra, std::uint64_t seed, bool grid = true) {
  Rng rng = MakeRng(seed);
  const int n = (grid ? 64 : 0) + extra;
  PerceptionData d;
  d.x.resize(n, 3);
  d.y.resize(n);
  d.se.resize(n);
  int i = 0;
  if (grid) {
    for (int a = 0; a < 4; ++a)
      for (int b = 0; b < 4; ++b)
        for (int c = 0; c < 4; ++c) d.x.row(i++) << a / 3.0, b / 3.0, c / 3.0;
  }
  for (; i < n; ++i) d.x.row(i) << Uniform01(rng), Uniform01(rng), Uniform01(rng);
  for (i = 0; i < n; ++i) {
    d.se(i) = UniformReal(rng, 0.05, 0.4);
    const Eigen::Vector3d xi = d.x.row(i).transpose();
    d.y(i) = Truth(xi.data()) + d.se(i) * Normal(rng);
  }
  return d;
}

GpHyperparameters Theta(double l0, double l1, double l2, double sf, double sn, double mu) {
  GpHyperparameters t;
  t.length_scales = Eigen::Vector3d(l0, l1, l2);
  t.signal_sd = sf;
  t.noise_sd = sn;
  t.mean = mu;
  return t;
}

// The dense oracle: K_y⁻¹ explicitly, k(x) by the textbook formula.
struct Oracle {
  Eigen::MatrixXd kinv;
  Eigen::VectorXd alpha;
  PerceptionData data;
  GpHyperparameters theta;

  double Kernel(const Eigen::VectorXd& a, const Eigen::VectorXd& b) const {
    const double d = ((a - b).array() / theta.length_scales.array()).matrix().norm();
    const double sf2 = theta.signal_sd * theta.signal_sd;
    return sf2 * (1.0 + std::sqrt(5.0) * d + 5.0 * d * d / 3.0) * std::exp(-std::sqrt(5.0) * d);
  }
  Oracle(const PerceptionData& dt, const GpHyperparameters& th) : data(dt), theta(th) {
    const Eigen::Index n = data.x.rows();
    Eigen::MatrixXd k(n, n);
    for (Eigen::Index i = 0; i < n; ++i)
      for (Eigen::Index j = 0; j < n; ++j)
        k(i, j) = Kernel(data.x.row(i).transpose(), data.x.row(j).transpose());
    k.diagonal().array() += data.se.array().square() + theta.noise_sd * theta.noise_sd;
    kinv = k.inverse();
    alpha = kinv * (data.y.array() - theta.mean).matrix();
  }
  PerceptionPrediction At(const Eigen::VectorXd& x) const {
    Eigen::VectorXd k(data.x.rows());
    for (Eigen::Index i = 0; i < k.size(); ++i) k(i) = Kernel(data.x.row(i).transpose(), x);
    return {theta.mean + k.dot(alpha), std::sqrt(std::max(0.0, Kernel(x, x) - k.dot(kinv * k)))};
  }
};

TEST_CASE("perception: posterior at fixed hyperparameters matches a dense oracle", "[perception]") {
  const PerceptionData data = Survey(20, 7);
  const GpHyperparameters theta = Theta(0.4, 0.7, 1.3, 0.9, 0.05, 2.5);
  Result<PerceptionModel> model = PerceptionModel::Condition(data, theta);
  REQUIRE(model.has_value());
  REQUIRE(model->size() == 84);
  REQUIRE(model->dim() == 3);
  const Oracle oracle(data, theta);
  CHECK((model->alpha() - oracle.alpha).cwiseAbs().maxCoeff() < 1e-9);
  const Eigen::MatrixXd& l = model->cholesky_lower();
  CHECK(l.triangularView<Eigen::StrictlyUpper>().toDenseMatrix().isZero(0.0));
  CHECK((l * l.transpose() - oracle.kinv.inverse()).cwiseAbs().maxCoeff() < 1e-10);

  Rng rng = MakeRng(11);
  Eigen::MatrixXd points(50, 3);
  for (Eigen::Index i = 0; i < points.rows(); ++i)
    points.row(i) << Uniform01(rng), Uniform01(rng), Uniform01(rng);
  Eigen::VectorXd mean, sd;
  model->PredictBatch(points, &mean, &sd);
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    const Eigen::VectorXd x = points.row(i).transpose();
    const PerceptionPrediction p = model->Predict(x.data());
    const PerceptionPrediction o = oracle.At(x);
    CHECK(p.mean == Approx(o.mean).epsilon(1e-10));
    CHECK(p.sd == Approx(o.sd).epsilon(1e-8));
    CHECK(model->PredictMean(x.data()) == Approx(p.mean).epsilon(1e-13));
    CHECK(mean(i) == Approx(p.mean).epsilon(1e-13));
    CHECK(sd(i) == Approx(p.sd).epsilon(1e-10));
  }
  // Far from every face the posterior returns to the prior.
  const double far[3] = {40.0, 40.0, 40.0};
  const PerceptionPrediction p = model->Predict(far);
  CHECK(p.mean == Approx(2.5).epsilon(1e-12));
  CHECK(p.sd == Approx(0.9).epsilon(1e-12));
  // The kernel helpers the region cover uses.
  const double a[3] = {0.1, 0.2, 0.3}, b[3] = {0.5, 0.1, 0.9};
  const double d = model->ArdDistance(a, b);
  CHECK(d == Approx(std::sqrt(1.0 + 1.0 / 49.0 + 0.36 / 1.69)).epsilon(1e-14));
  CHECK(model->KernelOfDistance(d) ==
        Approx(oracle.Kernel(Eigen::Vector3d(0.1, 0.2, 0.3), Eigen::Vector3d(0.5, 0.1, 0.9)))
            .epsilon(1e-14));
  CHECK(model->KernelOfDistance(0.0) == Approx(0.81).epsilon(1e-15));
  // The log marginal likelihood, R&W eq. 2.30, from the oracle.
  const Eigen::VectorXd r = data.y.array() - theta.mean;
  const double lml = -0.5 * r.dot(oracle.kinv * r) + 0.5 * std::log(oracle.kinv.determinant()) -
                     0.5 * 84.0 * std::log(2.0 * M_PI);
  CHECK(model->log_marginal_likelihood() == Approx(lml).epsilon(1e-10));
  Result<double> pure = LogMarginalLikelihood(data, theta);
  REQUIRE(pure.has_value());
  CHECK(*pure == model->log_marginal_likelihood());
  CHECK(model->hyperparameters().length_scales == theta.length_scales);
  CHECK(model->data().y == data.y);
}

TEST_CASE("perception: Predict does not allocate once its buffer has grown", "[perception]") {
  const Result<PerceptionModel> model =
      PerceptionModel::Condition(Survey(0, 3), Theta(0.5, 0.5, 0.5, 1.0, 0.1, 2.0));
  REQUIRE(model.has_value());
  const double x[3] = {0.3, 0.6, 0.2};
  const PerceptionPrediction first = model->Predict(x);
  Eigen::internal::set_is_malloc_allowed(false);
  const PerceptionPrediction again = model->Predict(x);
  const double mean = model->PredictMean(x);
  Eigen::internal::set_is_malloc_allowed(true);
  CHECK(again.mean == first.mean);
  CHECK(again.sd == first.sd);
  CHECK(mean == Approx(first.mean).epsilon(1e-13));
}

TEST_CASE("perception: one face", "[perception]") {
  PerceptionData data;
  data.x = Eigen::MatrixXd::Constant(1, 3, 0.5);
  data.y = Eigen::VectorXd::Constant(1, 3.0);
  data.se = Eigen::VectorXd::Constant(1, 0.2);
  const GpHyperparameters theta = Theta(0.5, 0.5, 0.5, 1.0, 0.1, 2.0);
  Result<PerceptionModel> model = PerceptionModel::Condition(data, theta);
  REQUIRE(model.has_value());
  // At the face: μ = μ0 + σ_f²/(σ_f² + s² + σ_n²) (y − μ0), σ² = σ_f² s_y²/(σ_f² + s_y²).
  const double sy2 = 0.04 + 0.01;
  const PerceptionPrediction p = model->Predict(data.x.data());
  CHECK(p.mean == Approx(2.0 + 1.0 / (1.0 + sy2)).epsilon(1e-14));
  CHECK(p.sd == Approx(std::sqrt(sy2 / (1.0 + sy2))).epsilon(1e-12));
  const LooDiagnostics loo = *model->LeaveOneOut();
  REQUIRE(loo.mean.size() == 1);
  CHECK(loo.mean(0) == Approx(2.0).epsilon(1e-14));  // the prior
  CHECK(loo.sd(0) == Approx(std::sqrt(1.0 + sy2)).epsilon(1e-14));
}

TEST_CASE("perception: bad input names the field", "[perception]") {
  const PerceptionData good = Survey(0, 5);
  const GpHyperparameters theta = Theta(0.5, 0.5, 0.5, 1.0, 0.1, 2.0);
  auto field_of = [](const PerceptionData& d, const GpHyperparameters& t) {
    Result<PerceptionModel> m = PerceptionModel::Condition(d, t);
    REQUIRE_FALSE(m.has_value());
    CHECK(m.error().code() == StatusCode::kInvalidArgument);
    return m.error().field();
  };
  PerceptionData d = good;
  d.x.resize(0, 3);
  d.y.resize(0);
  d.se.resize(0);
  CHECK(field_of(d, theta) == "x");
  d = good;
  d.x(3, 1) = std::numeric_limits<double>::quiet_NaN();
  CHECK(field_of(d, theta) == "x");
  d = good;
  d.x = Eigen::MatrixXd::Zero(64, 9);
  CHECK(field_of(d, theta) == "x");
  d = good;
  d.y.conservativeResize(63);
  CHECK(field_of(d, theta) == "y");
  d = good;
  d.y(0) = std::numeric_limits<double>::infinity();
  CHECK(field_of(d, theta) == "y");
  d = good;
  d.se(5) = -0.1;
  CHECK(field_of(d, theta) == "se");
  d = good;
  d.se.conservativeResize(10);
  CHECK(field_of(d, theta) == "se");
  GpHyperparameters t = theta;
  t.length_scales = Eigen::Vector2d(0.5, 0.5);
  CHECK(field_of(good, t) == "length_scales");
  t = theta;
  t.length_scales(2) = 0.0;
  CHECK(field_of(good, t) == "length_scales[2]");
  t = theta;
  t.signal_sd = -1.0;
  CHECK(field_of(good, t) == "signal_sd");
  t = theta;
  t.noise_sd = std::numeric_limits<double>::quiet_NaN();
  CHECK(field_of(good, t) == "noise_sd");
  t = theta;
  t.mean = std::numeric_limits<double>::infinity();
  CHECK(field_of(good, t) == "mean");
  Eigen::VectorXd g;
  Result<double> lml = LogMarginalLikelihood(good, t, &g);
  REQUIRE_FALSE(lml.has_value());
  CHECK(lml.error().field() == "mean");
}

TEST_CASE("perception: a singular K_y is FailedPrecondition", "[perception]") {
  // Two faces at the same point, no known noise and a nugget that underflows to 0 when
  // squared: K_y = σ_f² [[1, 1], [1, 1]] exactly.
  PerceptionData d;
  d.x = Eigen::MatrixXd::Constant(2, 3, 0.5);
  d.y = Eigen::Vector2d(1.0, 2.0);
  d.se = Eigen::Vector2d::Zero();
  const GpHyperparameters theta = Theta(0.5, 0.5, 0.5, 1.0, 1e-200, 0.0);
  Result<PerceptionModel> m = PerceptionModel::Condition(d, theta);
  REQUIRE_FALSE(m.has_value());
  CHECK(m.error().code() == StatusCode::kFailedPrecondition);
  Result<double> lml = LogMarginalLikelihood(d, theta);
  REQUIRE_FALSE(lml.has_value());
  CHECK(lml.error().code() == StatusCode::kFailedPrecondition);
}

// Central differences with one Richardson step (error O(h⁴)) of the log marginal
// likelihood in the gradient's variables (log ℓ_1..3, log σ_f, log σ_n, μ0).
Eigen::VectorXd FiniteDifferences(const PerceptionData& data, const GpHyperparameters& theta) {
  auto at = [&](int j, double step) {
    GpHyperparameters t = theta;
    if (j < 3) t.length_scales(j) *= std::exp(step);
    if (j == 3) t.signal_sd *= std::exp(step);
    if (j == 4) t.noise_sd *= std::exp(step);
    if (j == 5) t.mean += step;
    return *LogMarginalLikelihood(data, t);
  };
  Eigen::VectorXd g(6);
  const double h = 1e-3;
  for (int j = 0; j < 6; ++j) {
    const double d1 = (at(j, h) - at(j, -h)) / (2 * h);
    const double d2 = (at(j, h / 2) - at(j, -h / 2)) / h;
    g(j) = (4 * d2 - d1) / 3;
  }
  return g;
}

TEST_CASE("perception: the likelihood gradient matches finite differences", "[perception]") {
  const PerceptionData data = Survey(20, 21);
  const GpHyperparameters thetas[] = {
      Theta(0.5, 0.5, 0.5, 0.8, 0.1, 2.4), Theta(0.1, 2.0, 0.3, 1.7, 0.02, 1.0),
      Theta(3.0, 0.05, 8.0, 0.2, 0.5, 3.5), Theta(0.9, 0.4, 0.6, 5.0, 1e-4, -2.0),
      Theta(0.03, 0.03, 0.03, 1.0, 0.3, 2.0)};
  for (const GpHyperparameters& theta : thetas) {
    Eigen::VectorXd g;
    REQUIRE(LogMarginalLikelihood(data, theta, &g).has_value());
    REQUIRE(g.size() == 6);
    const Eigen::VectorXd fd = FiniteDifferences(data, theta);
    for (int j = 0; j < 6; ++j) {
      INFO("theta " << theta.length_scales.transpose() << " " << theta.signal_sd << " "
                    << theta.noise_sd << " " << theta.mean << ", component " << j << ": " << g(j)
                    << " vs " << fd(j));
      // Relative 1e-6, with an absolute floor of 1e-6 for components near 0.
      CHECK(std::abs(g(j) - fd(j)) <= 1e-6 * std::max(1.0, std::abs(fd(j))));
    }
  }
}

TEST_CASE("perception: the fit asks its cancel predicate before each start and evaluation",
          "[perception]") {
  const PerceptionData data = Survey(40, 31);
  PerceptionFitSummary plain_summary, asked_summary;
  Result<PerceptionModel> plain = PerceptionModel::Fit(data, {}, &plain_summary);
  int asked = 0;
  Result<PerceptionModel> same = PerceptionModel::Fit(data, {}, &asked_summary, [&asked] {
    ++asked;
    return false;
  });
  REQUIRE(plain.has_value());
  REQUIRE(same.has_value());
  // A predicate that never answers true changes nothing.
  CHECK(same->hyperparameters().length_scales == plain->hyperparameters().length_scales);
  CHECK(same->hyperparameters().noise_sd == plain->hyperparameters().noise_sd);
  CHECK(same->log_marginal_likelihood() == plain->log_marginal_likelihood());
  CHECK(asked_summary.evaluations == plain_summary.evaluations);
  // Once per start, once per likelihood evaluation, once before the final conditioning.
  CHECK(asked == asked_summary.starts + asked_summary.evaluations + 1);
  // Cancelled at its k-th question, the fit stops there: no question (so no evaluation)
  // after the one that answered true.
  for (const int k : {1, 2, 3, asked / 2, asked - 1, asked}) {
    INFO("cancelled at question " << k << " of " << asked);
    int calls = 0;
    Result<PerceptionModel> r =
        PerceptionModel::Fit(data, {}, nullptr, [&calls, k] { return ++calls >= k; });
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code() == StatusCode::kUnavailable);
    CHECK(r.error().message() == "cancelled");
    CHECK(calls == k);
  }
}

TEST_CASE("perception: the fit is deterministic and reaches a stationary point", "[perception]") {
  const PerceptionData data = Survey(40, 31);
  PerceptionFitSummary s1, s2;
  Result<PerceptionModel> a = PerceptionModel::Fit(data, {}, &s1);
  Result<PerceptionModel> b = PerceptionModel::Fit(data, {}, &s2);
  REQUIRE(a.has_value());
  REQUIRE(b.has_value());
  INFO(s1.message);
  const GpHyperparameters& ta = a->hyperparameters();
  const GpHyperparameters& tb = b->hyperparameters();
  CHECK(ta.length_scales == tb.length_scales);  // bit-identical
  CHECK(ta.signal_sd == tb.signal_sd);
  CHECK(ta.noise_sd == tb.noise_sd);
  CHECK(ta.mean == tb.mean);
  CHECK(a->log_marginal_likelihood() == b->log_marginal_likelihood());
  CHECK(s1.starts == 6);
  CHECK(s1.evaluations == s2.evaluations);
  CHECK(s1.best_start == s2.best_start);
  CHECK(s1.seconds >= 0.0);
  // The projected gradient is ~0: inside the box the gradient itself; at a bound only a
  // component pointing out of the box may remain. (This survey's optimum has μ0 at its
  // lower bound: a long-length-scale, large-σ_f ridge, the function being nearly linear.)
  Eigen::VectorXd g;
  REQUIRE(LogMarginalLikelihood(data, ta, &g).has_value());
  const PerceptionFitOptions o;
  const double y_lo = data.y.minCoeff() - (data.y.maxCoeff() - data.y.minCoeff()) - 1.0;
  auto stationary = [](double gj, double v, double lo, double hi) {
    if (v <= lo * (1 + 1e-9)) return gj <= 1e-4;   // at the lower bound: may point down
    if (v >= hi * (1 - 1e-9)) return gj >= -1e-4;  // at the upper bound: may point up
    return std::abs(gj) < 1e-4;
  };
  for (int c = 0; c < 3; ++c) {
    CHECK(stationary(g(c), ta.length_scales(c), o.min_length_scale, o.max_length_scale));
  }
  CHECK(stationary(g(3), ta.signal_sd, o.min_signal_sd, o.max_signal_sd));
  CHECK(stationary(g(4), ta.noise_sd, o.min_noise_sd, o.max_noise_sd));
  if (ta.mean > y_lo + 1e-12) CHECK(std::abs(g(5)) < 1e-4);
  if (ta.mean <= y_lo + 1e-12) CHECK(g(5) <= 0.0);
  CHECK(s1.fit_faces == 104);
  const double start0 =
      *LogMarginalLikelihood(data, Theta(0.5, 0.5, 0.5,
                                         std::sqrt((data.y.array() - data.y.mean()).square().sum() /
                                                   (static_cast<double>(data.y.size()) - 1)),
                                         0.1, data.y.mean()));
  CHECK(a->log_marginal_likelihood() > start0);
}

TEST_CASE("perception: fixed_mean holds mu0 and one start can be asked for", "[perception]") {
  const PerceptionData data = Survey(0, 41);
  PerceptionFitOptions o;
  o.fixed_mean = 1.25;
  o.starts = 1;
  PerceptionFitSummary s;
  Result<PerceptionModel> m = PerceptionModel::Fit(data, o, &s);
  REQUIRE(m.has_value());
  CHECK(m->hyperparameters().mean == 1.25);
  CHECK(s.starts == 1);
  CHECK(s.best_start == 0);
  o.fixed_mean = std::numeric_limits<double>::quiet_NaN();
  Result<PerceptionModel> bad = PerceptionModel::Fit(data, o);
  REQUIRE_FALSE(bad.has_value());
  CHECK(bad.error().field() == "fixed_mean");
}

TEST_CASE("perception: fit options are validated with field names", "[perception]") {
  const PerceptionData data = Survey(0, 43);
  auto field_of = [&](const PerceptionFitOptions& o) {
    Result<PerceptionModel> m = PerceptionModel::Fit(data, o);
    REQUIRE_FALSE(m.has_value());
    CHECK(m.error().code() == StatusCode::kInvalidArgument);
    return m.error().field();
  };
  PerceptionFitOptions o;
  o.min_length_scale = 0.0;
  CHECK(field_of(o) == "min_length_scale");
  o = {};
  o.max_length_scale = 0.01;
  CHECK(field_of(o) == "max_length_scale");
  o = {};
  o.max_signal_sd = std::numeric_limits<double>::infinity();
  CHECK(field_of(o) == "max_signal_sd");
  o = {};
  o.min_noise_sd = -1.0;
  CHECK(field_of(o) == "min_noise_sd");
  o = {};
  o.starts = 0;
  CHECK(field_of(o) == "starts");
  o.starts = 65;
  CHECK(field_of(o) == "starts");
  o = {};
  o.max_iterations = 0;
  CHECK(field_of(o) == "max_iterations");
  o = {};
  o.gradient_tolerance = -1.0;
  CHECK(field_of(o) == "gradient_tolerance");
  PerceptionData d = data;
  d.se(0) = -1.0;
  Result<PerceptionModel> m = PerceptionModel::Fit(d);
  REQUIRE_FALSE(m.has_value());
  CHECK(m.error().field() == "se");
}

TEST_CASE("perception: the fit recovers a smooth function with calibrated intervals",
          "[perception]") {
  // 64 grid faces + 96 random ones, y = Truth + N(0, se²), se known: the model is right,
  // so σ_n should come out small, the posterior mean close to Truth, and the LOO 90 %
  // intervals should hold about 90 % of the faces.
  const PerceptionData data = Survey(96, 51);
  PerceptionFitSummary s;
  Result<PerceptionModel> m = PerceptionModel::Fit(data, {}, &s);
  REQUIRE(m.has_value());
  INFO(s.message);
  const LooDiagnostics loo = *m->LeaveOneOut();
  // LOO residuals y_i − μ_−i have sd ≈ sqrt(s_i² + posterior var) ≥ the rms se of
  // U(0.05, 0.4), which is 0.247: a good fit is close to it, a bad one (e.g. the prior,
  // sd(y) ≈ 0.6) far above.
  CHECK(loo.rmse < 0.32);
  CHECK(loo.rmse > 0.2);
  // Binomial: n = 160 faces, sd of the covered share sqrt(0.9 · 0.1 / 160) = 0.024; ±0.08
  // is 3.4 sd (the faces are not independent, hence the margin).
  CHECK(std::abs(loo.coverage90 - 0.9) <= 0.08);
  // The latent posterior against the truth at 500 random points of the cube.
  Rng rng = MakeRng(52);
  double ss = 0.0;
  int inside = 0;
  for (int i = 0; i < 500; ++i) {
    const double x[3] = {Uniform01(rng), Uniform01(rng), Uniform01(rng)};
    const PerceptionPrediction p = m->Predict(x);
    const double e = Truth(x) - p.mean;
    ss += e * e;
    if (std::abs(e) <= 1.6448536269514722 * p.sd) ++inside;
  }
  CHECK(std::sqrt(ss / 500) < 0.1);
  CHECK(inside >= 350);  // the points are strongly correlated: a loose floor
  CHECK(m->hyperparameters().noise_sd < 0.1);
}

namespace {

// The posterior at face i of the model conditioned on every face but i: μ_−i, and σ_−i²
// with the face's own noise (the closed form's oracle).
std::pair<double, double> RefitWithout(const PerceptionData& data, const GpHyperparameters& theta,
                                       Eigen::Index i) {
  const Eigen::Index n = data.y.size();
  PerceptionData rest;
  rest.x.resize(n - 1, 3);
  rest.y.resize(n - 1);
  rest.se.resize(n - 1);
  for (Eigen::Index j = 0, r = 0; j < n; ++j) {
    if (j == i) continue;
    rest.x.row(r) = data.x.row(j);
    rest.y(r) = data.y(j);
    rest.se(r) = data.se(j);
    ++r;
  }
  Result<PerceptionModel> refit = PerceptionModel::Condition(rest, theta);
  REQUIRE(refit.has_value());
  const Eigen::Vector3d xi = data.x.row(i).transpose();
  const PerceptionPrediction p = refit->Predict(xi.data());
  return {p.mean, p.sd * p.sd + data.se(i) * data.se(i) + theta.noise_sd * theta.noise_sd};
}

}  // namespace

TEST_CASE("perception: closed-form leave-one-out equals refits without the face", "[perception]") {
  const PerceptionData data = Survey(10, 61);
  const GpHyperparameters theta = Theta(0.6, 0.8, 0.4, 0.7, 0.05, 2.3);
  Result<PerceptionModel> model = PerceptionModel::Condition(data, theta);
  REQUIRE(model.has_value());
  const LooDiagnostics loo = *model->LeaveOneOut();
  const Eigen::Index n = data.y.size();
  REQUIRE(loo.mean.size() == n);
  REQUIRE(loo.sd.size() == n);
  double ss = 0.0;
  int inside = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const auto [mean, var] = RefitWithout(data, theta, i);
    CHECK(loo.mean(i) == Approx(mean).epsilon(1e-10));
    CHECK(loo.sd(i) == Approx(std::sqrt(var)).epsilon(1e-9));
    const double e = data.y(i) - mean;
    ss += e * e;
    if (std::abs(e) <= 1.6448536269514722 * std::sqrt(var)) ++inside;
  }
  CHECK(loo.rmse == Approx(std::sqrt(ss / static_cast<double>(n))).epsilon(1e-10));
  CHECK(loo.coverage90 == static_cast<double>(inside) / static_cast<double>(n));
}

TEST_CASE("perception: leave-one-out over several blocks of faces, and cancelled", "[perception]") {
  // 300 faces: three blocks of the closed form (128, 128, 44); faces at and around the
  // block edges against refits without them.
  const PerceptionData data = Survey(300 - 64, 62);
  REQUIRE(data.y.size() == 300);
  const GpHyperparameters theta = Theta(0.5, 0.7, 0.6, 0.8, 0.05, 2.4);
  Result<PerceptionModel> model = PerceptionModel::Condition(data, theta);
  REQUIRE(model.has_value());
  int asked = 0;
  Result<LooDiagnostics> loo = model->LeaveOneOut([&asked] {
    ++asked;
    return false;
  });
  REQUIRE(loo.has_value());
  CHECK(asked == 3);  // once per block
  for (const Eigen::Index i : {0, 1, 127, 128, 129, 255, 256, 257, 299}) {
    INFO("face " << i);
    const auto [mean, var] = RefitWithout(data, theta, i);
    CHECK(loo->mean(i) == Approx(mean).epsilon(1e-9));
    CHECK(loo->sd(i) == Approx(std::sqrt(var)).epsilon(1e-9));
  }
  int calls = 0;
  Result<LooDiagnostics> cancelled = model->LeaveOneOut([&calls] { return ++calls >= 2; });
  REQUIRE_FALSE(cancelled.has_value());
  CHECK(cancelled.error().code() == StatusCode::kUnavailable);
  CHECK(calls == 2);
}

TEST_CASE("perception: level boundaries lie halfway between the bins", "[perception]") {
  Result<std::vector<double>> b = LevelBoundaries({1.0, 2.0, 3.0}, {1.5, 2.6, 3.9});
  REQUIRE(b.has_value());
  CHECK(*b == std::vector<double>{1.75, 2.8});
  b = LevelBoundaries({1.0}, {3.0});
  REQUIRE(b.has_value());
  CHECK(b->empty());
  b = LevelBoundaries({1.0, 2.0}, {2.0, 3.0});  // touching bins are fine
  REQUIRE(b.has_value());
  CHECK(*b == std::vector<double>{2.0});
  auto field_of = [](const std::vector<double>& lo, const std::vector<double>& hi) {
    Result<std::vector<double>> r = LevelBoundaries(lo, hi);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code() == StatusCode::kInvalidArgument);
    return r.error().field();
  };
  CHECK(field_of({}, {}) == "bins");
  CHECK(field_of({1.0, 2.0}, {1.5}) == "bins");
  CHECK(field_of({1.0, 2.0}, {2.5, 3.0}) == "bins");  // overlap
  CHECK(field_of({2.0, 1.0}, {2.5, 1.5}) == "bins");  // out of order
  CHECK(field_of({1.0, 2.0}, {0.5, 3.0}) == "bins");  // min above max
  CHECK(field_of({1.0, std::nan("")}, {1.5, 3.0}) == "bins");
  CHECK(field_of({1.0, 1.0, 1.0}, {1.0, 1.0, 1.0}) == "bins");  // coinciding boundaries
}

TEST_CASE("perception: level confidence", "[perception]") {
  const std::vector<double> b = {1.75, 2.8};
  // Hand values (SciPy 1.10 norm.cdf / norm.sf): μ = 2, σ = 0.5.
  const PerceptionPrediction p{2.0, 0.5};
  CHECK(LevelConfidence(p, b, 0) == Approx(0.3085375387259869).epsilon(1e-14));
  CHECK(LevelConfidence(p, b, 1) == Approx(0.6366631695744551).epsilon(1e-14));
  CHECK(LevelConfidence(p, b, 2) == Approx(0.054799291699557974).epsilon(1e-13));
  // σ = 0: the indicator of [b_{k−1}, b_k), closed below.
  CHECK(LevelConfidence({1.75, 0.0}, b, 0) == 0.0);
  CHECK(LevelConfidence({1.75, 0.0}, b, 1) == 1.0);
  CHECK(LevelConfidence({2.8, 0.0}, b, 1) == 0.0);
  CHECK(LevelConfidence({2.8, 0.0}, b, 2) == 1.0);
  CHECK(LevelConfidence({-50.0, 0.0}, b, 0) == 1.0);
  // The open ends: the levels sum to 1 anywhere.
  for (double mu : {-100.0, 0.0, 1.75, 2.2, 2.8, 3.0, 100.0}) {
    for (double sd : {0.0, 1e-9, 0.01, 0.3, 2.0, 1e6}) {
      const PerceptionPrediction q{mu, sd};
      const double sum =
          LevelConfidence(q, b, 0) + LevelConfidence(q, b, 1) + LevelConfidence(q, b, 2);
      CHECK(sum == Approx(1.0).epsilon(1e-14));
    }
  }
  // One level: certain. Far tails without cancellation: Φ(9) − Φ(8) = Q(8) − Q(9).
  CHECK(LevelConfidence({3.0, 1.0}, {}, 0) == 1.0);
  CHECK(LevelConfidence({0.0, 1.0}, {8.0, 9.0}, 1) == Approx(6.219831985865787e-16).epsilon(1e-12));
  CHECK(LevelConfidence({0.0, 1.0}, {-9.0, -8.0}, 1) ==
        Approx(6.219831985865787e-16).epsilon(1e-12));
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  REQUIRE(in.good());
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

const Json& Golden() {
  static const Json j =
      Json::parse(ReadFile(std::string(SMILED_TEST_DATA_DIR) + "/perception_golden.json"));
  return j;
}

Eigen::MatrixXd MatrixOf(const Json& rows) {
  Eigen::MatrixXd m(static_cast<Eigen::Index>(rows.size()),
                    static_cast<Eigen::Index>(rows.at(0).size()));
  for (Eigen::Index i = 0; i < m.rows(); ++i)
    for (Eigen::Index j = 0; j < m.cols(); ++j)
      m(i, j) = rows.at(static_cast<size_t>(i)).at(static_cast<size_t>(j)).get<double>();
  return m;
}

Eigen::VectorXd VectorOf(const Json& values) {
  Eigen::VectorXd v(static_cast<Eigen::Index>(values.size()));
  for (Eigen::Index i = 0; i < v.size(); ++i) v(i) = values.at(static_cast<size_t>(i));
  return v;
}

PerceptionData GoldenData() {
  const Json& g = Golden();
  return {MatrixOf(g.at("x")), VectorOf(g.at("y")), VectorOf(g.at("se"))};
}

GpHyperparameters ThetaOf(const Json& t) {
  GpHyperparameters theta;
  theta.length_scales = VectorOf(t.at("length_scales"));
  theta.signal_sd = t.at("signal_sd");
  theta.noise_sd = t.at("noise_sd");
  theta.mean = t.at("mean");
  return theta;
}

// Relative 1e-9, with an absolute floor: |a − b| ≤ 1e-9 · max(|b|, 1e-3). The floor only
// matters for sd values below 1e-3 (none in the golden set; near 0 the relative error of
// sqrt(σ_f² − ‖v‖²) is dominated by cancellation in either implementation).
bool Close(double a, double b) { return std::abs(a - b) <= 1e-9 * std::max(std::abs(b), 1e-3); }

TEST_CASE("perception: posterior and likelihood match scikit-learn at fixed theta",
          "[perception]") {
  const Json& fixed = Golden().at("fixed");
  const PerceptionData data = GoldenData();
  REQUIRE(data.y.size() == 104);
  Result<PerceptionModel> model = PerceptionModel::Condition(data, ThetaOf(fixed.at("theta")));
  REQUIRE(model.has_value());
  CHECK(Close(model->log_marginal_likelihood(), fixed.at("log_marginal_likelihood")));
  const Eigen::MatrixXd points = MatrixOf(fixed.at("points"));
  const Eigen::VectorXd want_mean = VectorOf(fixed.at("mean")), want_sd = VectorOf(fixed.at("sd"));
  REQUIRE(points.rows() == 1000);
  Eigen::VectorXd mean, sd;
  model->PredictBatch(points, &mean, &sd);
  int bad = 0;
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    const Eigen::VectorXd x = points.row(i).transpose();
    const PerceptionPrediction p = model->Predict(x.data());
    if (!Close(p.mean, want_mean(i)) || !Close(p.sd, want_sd(i)) || !Close(mean(i), want_mean(i)) ||
        !Close(sd(i), want_sd(i))) {
      INFO("point " << i << ": mean " << p.mean << " / " << mean(i) << " vs " << want_mean(i)
                    << ", sd " << p.sd << " / " << sd(i) << " vs " << want_sd(i));
      CHECK(false);
      ++bad;
    }
  }
  CHECK(bad == 0);
  CHECK(want_sd.minCoeff() > 1e-3);  // the floor of Close() is not what makes this pass
}

TEST_CASE("perception: the fit reaches scikit-learn's optimum (20 restarts)", "[perception]") {
  const Json& opt = Golden().at("optimum");
  const PerceptionData data = GoldenData();
  const double sklearn_lml = opt.at("log_marginal_likelihood");
  // The same function: our likelihood at sklearn's θ (σ_n² = its WhiteKernel noise_level,
  // μ0 = the mean it subtracted) is its value.
  Result<double> at_sklearn = LogMarginalLikelihood(data, ThetaOf(opt.at("theta")));
  REQUIRE(at_sklearn.has_value());
  CHECK(Close(*at_sklearn, sklearn_lml));
  // Same space (μ0 held where sklearn held it), same box.
  PerceptionFitOptions o;
  o.fixed_mean = opt.at("fixed_mean").get<double>();
  PerceptionFitSummary s;
  Result<PerceptionModel> held = PerceptionModel::Fit(data, o, &s);
  REQUIRE(held.has_value());
  INFO("held mu0: " << held->log_marginal_likelihood() << " vs sklearn " << sklearn_lml << "; "
                    << s.message);
  CHECK(held->log_marginal_likelihood() >= sklearn_lml - 1e-6);
  CHECK(held->hyperparameters().mean == o.fixed_mean);
  // μ0 fitted as well: a larger space, never worse.
  Result<PerceptionModel> free = PerceptionModel::Fit(data, {}, &s);
  REQUIRE(free.has_value());
  INFO("free mu0: " << free->log_marginal_likelihood() << "; " << s.message);
  CHECK(free->log_marginal_likelihood() >= sklearn_lml - 1e-6);
  CHECK(free->log_marginal_likelihood() >= held->log_marginal_likelihood() - 1e-6);
}

TEST_CASE("perception: many faces are fitted on an evenly spaced subset", "[perception]") {
  const PerceptionData data = Survey(80, 71, false);
  PerceptionFitOptions o;
  o.max_fit_faces = 40;
  PerceptionFitSummary s;
  Result<PerceptionModel> m = PerceptionModel::Fit(data, o, &s);
  REQUIRE(m.has_value());
  CHECK(s.fit_faces == 40);
  CHECK(m->size() == 80);  // conditioned on all faces
  CHECK(s.starts == 6);    // ≤ 500 faces: every start
  // The θ is the one a fit on the subset finds.
  PerceptionData sub;
  sub.x.resize(40, 3);
  sub.y.resize(40);
  sub.se.resize(40);
  for (int k = 0; k < 40; ++k) {
    sub.x.row(k) = data.x.row(2 * k);
    sub.y(k) = data.y(2 * k);
    sub.se(k) = data.se(2 * k);
  }
  PerceptionFitOptions same = o;
  same.fixed_mean.reset();
  Result<PerceptionModel> on_sub = PerceptionModel::Fit(sub, same);
  REQUIRE(on_sub.has_value());
  CHECK(on_sub->hyperparameters().length_scales == m->hyperparameters().length_scales);
  CHECK(on_sub->hyperparameters().noise_sd == m->hyperparameters().noise_sd);
  o.max_fit_faces = 7;
  Result<PerceptionModel> bad = PerceptionModel::Fit(data, o);
  REQUIRE_FALSE(bad.has_value());
  CHECK(bad.error().field() == "max_fit_faces");
  o = {};
  o.starts_many_faces = 0;
  bad = PerceptionModel::Fit(data, o);
  REQUIRE_FALSE(bad.has_value());
  CHECK(bad.error().field() == "starts_many_faces");
}

TEST_CASE("perception: the fit at one face and on degenerate data", "[perception]") {
  // One face: no pairs, so ℓ has no gradient; μ0 = y, and σ_f, σ_n shrink to their lower
  // bounds (log p = −½ log(σ_f² + s² + σ_n²) − ½ log 2π).
  PerceptionData one;
  one.x = Eigen::MatrixXd::Constant(1, 3, 0.5);
  one.y = Eigen::VectorXd::Constant(1, 3.0);
  one.se = Eigen::VectorXd::Constant(1, 0.2);
  PerceptionFitSummary s;
  Result<PerceptionModel> m = PerceptionModel::Fit(one, {}, &s);
  REQUIRE(m.has_value());
  CHECK(m->hyperparameters().mean == Approx(3.0).epsilon(1e-12));
  CHECK(m->hyperparameters().signal_sd == Approx(1e-3).epsilon(1e-6));
  // σ_n stops once ∂/∂log σ_n = −σ_n²/K_y is below the 1e-8 gradient tolerance (σ_n ~ 2e-5,
  // not its bound 1e-6), which moves log p by ~σ_n²/(2 K_y) ≈ 5e-9: hence 1e-7 relative.
  CHECK(m->log_marginal_likelihood() ==
        Approx(-0.5 * std::log(0.04 + 1e-6 + 1e-12) - 0.5 * std::log(2 * M_PI)).epsilon(1e-7));
  // Ten copies of one face with no known noise: K_y is nearly singular everywhere except
  // at a large nugget. The fit either returns a finite model or says every start failed;
  // it never crashes or hangs.
  PerceptionData same;
  same.x = Eigen::MatrixXd::Constant(10, 3, 0.25);
  same.y = Eigen::VectorXd::LinSpaced(10, 1.0, 2.0);
  same.se = Eigen::VectorXd::Zero(10);
  Result<PerceptionModel> d = PerceptionModel::Fit(same, {}, &s);
  if (d.has_value()) {
    CHECK(std::isfinite(d->log_marginal_likelihood()));
    const PerceptionPrediction p = d->Predict(same.x.data());
    CHECK(std::isfinite(p.mean));
    CHECK(std::isfinite(p.sd));
  } else {
    CHECK(d.error().code() == StatusCode::kInternal);
  }
}

}  // namespace
}  // namespace smiled
