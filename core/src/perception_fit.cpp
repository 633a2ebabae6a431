// The perception model's hyperparameters (DESIGN §11): the log marginal likelihood, its
// analytic gradient (R&W eq. 5.9), and the L-BFGS-B fit from fixed starts (LBFGSpp).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <functional>
#include <limits>
#include <string>
#include <utility>

#include <LBFGSB.h>
#include <Eigen/Core>

#include "perception_internal.h"
#include "smiled/perception.h"

namespace smiled {

using perception_internal::Factorization;
using perception_internal::kSqrt5;

// Above this many faces, Fit uses PerceptionFitOptions::starts_many_faces starts.
constexpr Eigen::Index kManyFaces = 500;

namespace {

// ∂ log p(y | θ) / ∂(log ℓ_1..d, log σ_f, log σ_n, μ0) at a factorisation of K_y:
// ½ tr((ααᵀ − K_y⁻¹) ∂K_y/∂θ_j) (R&W eq. 5.9) and 1ᵀα for μ0. With W = ααᵀ − K_y⁻¹
// and r the ARD distance of a pair, s = √5 r:
//   ∂k/∂log ℓ_c = σ_f² (5/3) e^{−s} (1 + s) (x_c − x'_c)² / ℓ_c²,
//   ∂K_y/∂log σ_f = 2K,  ∂K_y/∂log σ_n = 2σ_n² I.
// Each unordered pair is visited once (W and ∂K are symmetric: the ½ cancels the pair).
Eigen::VectorXd Gradient(const PerceptionData& data, const GpHyperparameters& theta,
                         const Factorization& f) {
  const Eigen::Index n = data.x.rows();
  const Eigen::Index d = data.x.cols();
  const Eigen::MatrixXd linv = perception_internal::InverseOfLower(f.l);
  Eigen::MatrixXd kinv = Eigen::MatrixXd::Zero(n, n);  // lower triangle: L⁻ᵀ L⁻¹
  kinv.selfadjointView<Eigen::Lower>().rankUpdate(linv.transpose());
  const double sf2 = theta.signal_sd * theta.signal_sd;
  const Eigen::VectorXd& a = f.alpha;
  Eigen::VectorXd g = Eigen::VectorXd::Zero(d + 3);
  double ls_part[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  double sf_part = 0.0;
  for (Eigen::Index j = 0; j < n; ++j) {
    const double* zj = f.z.col(j).data();
    for (Eigen::Index i = j + 1; i < n; ++i) {
      const double* zi = f.z.col(i).data();
      double r2 = 0.0;
      for (Eigen::Index c = 0; c < d; ++c) r2 += (zi[c] - zj[c]) * (zi[c] - zj[c]);
      const double s = kSqrt5 * std::sqrt(r2);
      const double e = std::exp(-s);
      const double w = a(i) * a(j) - kinv(i, j);
      sf_part += w * (1.0 + s + s * s / 3.0) * e;
      const double wg = w * (5.0 / 3.0) * e * (1.0 + s);
      for (Eigen::Index c = 0; c < d; ++c) ls_part[c] += wg * (zi[c] - zj[c]) * (zi[c] - zj[c]);
    }
  }
  double w_trace = 0.0;  // tr(W)
  for (Eigen::Index j = 0; j < n; ++j) w_trace += a(j) * a(j) - kinv(j, j);
  for (Eigen::Index c = 0; c < d; ++c) g(c) = sf2 * ls_part[c];
  g(d) = 2.0 * sf2 * sf_part + sf2 * w_trace;
  g(d + 1) = theta.noise_sd * theta.noise_sd * w_trace;
  g(d + 2) = a.sum();
  return g;
}

bool PositiveFinite(double v) { return std::isfinite(v) && v > 0.0; }

Status CheckRange(double lo, double hi, const char* lo_name, const char* hi_name) {
  if (!PositiveFinite(lo)) return Status::InvalidArgument("must be finite and > 0", lo_name);
  if (!PositiveFinite(hi) || hi < lo) {
    return Status::InvalidArgument(std::string("must be finite and >= ") + lo_name, hi_name);
  }
  return Status::Ok();
}

}  // namespace

Status PerceptionFitOptions::Validate() const {
  if (Status s =
          CheckRange(min_length_scale, max_length_scale, "min_length_scale", "max_length_scale");
      !s.ok()) {
    return s;
  }
  if (Status s = CheckRange(min_signal_sd, max_signal_sd, "min_signal_sd", "max_signal_sd");
      !s.ok()) {
    return s;
  }
  if (Status s = CheckRange(min_noise_sd, max_noise_sd, "min_noise_sd", "max_noise_sd"); !s.ok()) {
    return s;
  }
  if (starts < 1 || starts > 64) return Status::InvalidArgument("must be in [1, 64]", "starts");
  if (max_iterations < 1 || max_iterations > 10000) {
    return Status::InvalidArgument("must be in [1, 10000]", "max_iterations");
  }
  if (!std::isfinite(gradient_tolerance) || gradient_tolerance < 0.0) {
    return Status::InvalidArgument("must be finite and >= 0", "gradient_tolerance");
  }
  if (max_fit_faces < 8 || max_fit_faces > 100000) {
    return Status::InvalidArgument("must be in [8, 100000]", "max_fit_faces");
  }
  if (starts_many_faces < 1 || starts_many_faces > 64) {
    return Status::InvalidArgument("must be in [1, 64]", "starts_many_faces");
  }
  if (fixed_mean.has_value() && !std::isfinite(*fixed_mean)) {
    return Status::InvalidArgument("must be finite", "fixed_mean");
  }
  return Status::Ok();
}

Result<double> LogMarginalLikelihood(const PerceptionData& data, const GpHyperparameters& theta,
                                     Eigen::VectorXd* gradient) {
  if (Status s = data.Validate(); !s.ok()) return Unexpected(s);
  if (Status s = theta.Validate(static_cast<int>(data.x.cols())); !s.ok()) return Unexpected(s);
  Result<Factorization> f = perception_internal::Factorize(data, theta);
  if (!f) return Unexpected(f.error());
  if (gradient != nullptr) *gradient = Gradient(data, theta, *f);
  return f->log_marginal_likelihood;
}

namespace {

struct NotPositiveDefinite : std::exception {
  const char* what() const noexcept override {
    return "K_y is not positive definite at a trial point";
  }
};

// Thrown by the objective when the fit's cancel predicate answers true; ends every start.
struct FitCancelled {};

// The optimiser's variables: v = (log ℓ_1..d, log σ_f, log σ_n). μ0 is not among them:
// for given (ℓ, σ_f, σ_n) the likelihood is a concave quadratic in μ0, maximised in closed
// form (BestMean, clamped into its bounds), so the optimiser works on the profile
// likelihood max over μ0 of log p. Its gradient is the partial gradient at that μ0 (inside
// the bounds ∂/∂μ0 = 0; at a bound μ0 is locally constant). This removes the strongly
// coupled (σ_f, μ0) direction that made line searches fail. fixed_mean holds μ0 instead.
struct Packing {
  int dim = 0;
  bool fit_mean = true;
  double fixed_mean = 0.0;
  double mean_lo = 0.0, mean_hi = 0.0;

  int size() const { return dim + 2; }
  GpHyperparameters Unpack(const Eigen::VectorXd& v) const {
    GpHyperparameters t;
    t.length_scales = v.head(dim).array().exp();
    t.signal_sd = std::exp(v(dim));
    t.noise_sd = std::exp(v(dim + 1));
    t.mean = fixed_mean;
    return t;
  }
  Eigen::VectorXd Pack(const GpHyperparameters& t) const {
    Eigen::VectorXd v(size());
    v.head(dim) = t.length_scales.array().log();
    v(dim) = std::log(t.signal_sd);
    v(dim + 1) = std::log(t.noise_sd);
    return v;
  }
};

// −max_μ0 log p(y | θ(v)) and its gradient for LBFGSpp; remembers the best point it
// evaluated (the solver's own x may be a worse trial point when a line search throws).
struct Objective {
  const PerceptionData& data;
  const Packing& packing;
  const std::function<bool()>& cancelled;
  double best_value = std::numeric_limits<double>::infinity();
  GpHyperparameters best;
  int evaluations = 0;

  double operator()(const Eigen::VectorXd& v, Eigen::VectorXd& grad) {
    if (cancelled && cancelled()) throw FitCancelled{};
    ++evaluations;
    GpHyperparameters theta = packing.Unpack(v);
    Factorization f;
    if (!perception_internal::FactorCovariance(data, theta, &f).ok()) {
      throw NotPositiveDefinite();
    }
    if (packing.fit_mean) {
      theta.mean = perception_internal::BestMean(data, f, packing.mean_lo, packing.mean_hi);
    }
    perception_internal::SetMean(data, theta.mean, &f);
    const Eigen::VectorXd g = Gradient(data, theta, f);
    grad = -g.head(packing.size());
    const double value = -f.log_marginal_likelihood;
    if (!std::isfinite(value) || !grad.allFinite()) throw NotPositiveDefinite();
    if (value < best_value) {
      best_value = value;
      best = theta;
    }
    return value;
  }
};

// The radical inverse of `index` in `base` (the Halton sequence's coordinate).
double RadicalInverse(int index, int base) {
  double result = 0.0, f = 1.0 / base;
  for (int i = index; i > 0; i /= base, f /= base) result += f * (i % base);
  return result;
}

// Start k (see PerceptionFitOptions::starts).
GpHyperparameters StartPoint(int k, int dim, double y_mean, double y_sd) {
  GpHyperparameters t;
  t.mean = y_mean;
  if (k == 0) {
    t.length_scales = Eigen::VectorXd::Constant(dim, 0.5);
    t.signal_sd = y_sd;
    t.noise_sd = 0.1;
    return t;
  }
  static constexpr int kPrimes[10] = {2, 3, 5, 7, 11, 13, 17, 19, 23, 29};
  t.length_scales.resize(dim);
  for (int c = 0; c < dim; ++c) {
    t.length_scales(c) = 0.05 * std::pow(100.0, RadicalInverse(k, kPrimes[c]));  // [0.05, 5)
  }
  t.signal_sd = y_sd * std::pow(9.0, RadicalInverse(k, kPrimes[dim]) - 0.5);        // sd/3..3 sd
  t.noise_sd = y_sd * std::pow(1000.0, RadicalInverse(k, kPrimes[dim + 1]) - 1.0);  // 1e-3 sd..sd
  return t;
}

}  // namespace

namespace {

// The faces the optimiser sees: all of them, or `limit` evenly spaced ones (index
// ⌊k n / limit⌋, k = 0..limit−1) when there are more.
PerceptionData FitSubset(const PerceptionData& data, int limit) {
  const Eigen::Index n = data.y.size();
  if (n <= limit) return data;
  PerceptionData sub;
  sub.x.resize(limit, data.x.cols());
  sub.y.resize(limit);
  sub.se.resize(limit);
  for (Eigen::Index k = 0; k < limit; ++k) {
    const Eigen::Index i = k * n / limit;
    sub.x.row(k) = data.x.row(i);
    sub.y(k) = data.y(i);
    sub.se(k) = data.se(i);
  }
  return sub;
}

// One L-BFGS-B run per start on `data`; the best θ found, or +∞ in *best_value when every
// start failed. Appends to `sum`. Returns early with *was_cancelled set once `cancelled`
// answered true (asked before each start and by the objective before each evaluation).
GpHyperparameters RunStarts(const PerceptionData& data, const PerceptionFitOptions& options,
                            const Packing& packing, int starts, PerceptionFitSummary* sum,
                            double* best_value, const std::function<bool()>& cancelled,
                            bool* was_cancelled) {
  const int dim = packing.dim;
  const Eigen::Index n = data.y.size();
  const double y_mean = data.y.mean();
  double y_sd =
      n > 1 ? std::sqrt((data.y.array() - y_mean).square().sum() / static_cast<double>(n - 1))
            : 0.0;
  if (!(y_sd > 0.0)) y_sd = 1.0;
  GpHyperparameters lo, hi;
  lo.length_scales = Eigen::VectorXd::Constant(dim, options.min_length_scale);
  hi.length_scales = Eigen::VectorXd::Constant(dim, options.max_length_scale);
  lo.signal_sd = options.min_signal_sd;
  hi.signal_sd = options.max_signal_sd;
  lo.noise_sd = options.min_noise_sd;
  hi.noise_sd = options.max_noise_sd;
  const Eigen::VectorXd lb = packing.Pack(lo), ub = packing.Pack(hi);

  LBFGSpp::LBFGSBParam<double> param;
  param.epsilon = options.gradient_tolerance;
  param.epsilon_rel = 0.0;  // the absolute projected-gradient test only
  param.past = 1;           // and stop when −log p stops decreasing (relative 1e-12)
  param.delta = 1e-12;
  param.max_iterations = options.max_iterations;
  LBFGSpp::LBFGSBSolver<double> solver(param);

  *best_value = std::numeric_limits<double>::infinity();
  GpHyperparameters best;
  *was_cancelled = false;
  for (int k = 0; k < starts; ++k) {
    if (cancelled && cancelled()) {
      *was_cancelled = true;
      return best;
    }
    Eigen::VectorXd v = packing.Pack(StartPoint(k, dim, y_mean, y_sd)).cwiseMax(lb).cwiseMin(ub);
    Objective objective{data, packing, cancelled, std::numeric_limits<double>::infinity(), {}, 0};
    double fx = 0.0;
    try {
      sum->iterations += solver.minimize(objective, v, fx, lb, ub);
    } catch (const FitCancelled&) {
      *was_cancelled = true;
      return best;
    } catch (const std::exception& e) {
      // LBFGSpp throws when a line search fails (often right at the optimum, where no step
      // decreases −log p in floating point); the start's best point still counts.
      if (!sum->message.empty()) sum->message += "; ";
      sum->message += "start " + std::to_string(k) + ": " + e.what();
    }
    sum->evaluations += objective.evaluations;
    ++sum->starts;
    if (objective.best_value < *best_value) {
      *best_value = objective.best_value;
      best = objective.best;
      sum->best_start = k;
    }
  }
  return best;
}

}  // namespace

Result<PerceptionModel> PerceptionModel::Fit(PerceptionData data,
                                             const PerceptionFitOptions& options,
                                             PerceptionFitSummary* summary,
                                             const std::function<bool()>& cancelled) {
  const auto t0 = std::chrono::steady_clock::now();
  if (Status s = data.Validate(); !s.ok()) return Unexpected(s);
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  const Eigen::Index n = data.y.size();
  const double y_min = data.y.minCoeff(), y_max = data.y.maxCoeff();
  Packing packing;
  packing.dim = static_cast<int>(data.x.cols());
  packing.fit_mean = !options.fixed_mean.has_value();
  packing.fixed_mean = options.fixed_mean.value_or(0.0);
  packing.mean_lo = y_min - (y_max - y_min) - 1.0;
  packing.mean_hi = y_max + (y_max - y_min) + 1.0;

  PerceptionFitSummary sum;
  const PerceptionData fit_data = FitSubset(data, options.max_fit_faces);
  sum.fit_faces = static_cast<int>(fit_data.y.size());
  const int starts =
      n > kManyFaces ? std::min(options.starts, options.starts_many_faces) : options.starts;
  double best_value = 0.0;
  bool was_cancelled = false;
  const GpHyperparameters best =
      RunStarts(fit_data, options, packing, starts, &sum, &best_value, cancelled, &was_cancelled);
  if (was_cancelled || (cancelled && cancelled())) {
    return Unexpected(Status::Unavailable("cancelled"));
  }
  if (!std::isfinite(best_value)) {
    return Unexpected(Status::Internal("every start of the perception fit failed: " + sum.message));
  }
  Result<PerceptionModel> model = Condition(std::move(data), best);
  sum.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (summary != nullptr) *summary = std::move(sum);
  return model;
}

}  // namespace smiled
