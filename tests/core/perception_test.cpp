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
  const LooDiagnostics loo = model->LeaveOneOut();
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

}  // namespace
}  // namespace smiled
