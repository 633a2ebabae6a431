// The bounded blendshape solve (DESIGN §5): exact fit first, then the rest pose.
//
// Eigen's malloc guard is compiled into this file as well, so a test that calls
// Eigen::internal::set_is_malloc_allowed(false) around Solve() checks the allocations made
// here (the flag lives in an inline function shared by every translation unit).
#ifndef EIGEN_RUNTIME_NO_MALLOC
#define EIGEN_RUNTIME_NO_MALLOC
#endif

#include "smiled/solver.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <unordered_map>
#include <unordered_set>

#include <Eigen/Cholesky>

namespace smiled {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

bool PositiveFinite(double v) { return std::isfinite(v) && v > 0.0; }

}  // namespace

std::string_view SolverTerminationName(SolverTermination termination) {
  switch (termination) {
    case SolverTermination::kConverged:
      return "converged";
    case SolverTermination::kGradientTolerance:
      return "gradient_tolerance";
    case SolverTermination::kStepTolerance:
      return "step_tolerance";
    case SolverTermination::kMaxIterations:
      return "max_iterations";
    case SolverTermination::kDegenerateGeometry:
      return "degenerate_geometry";
    case SolverTermination::kInvalidTarget:
      return "invalid_target";
  }
  return "unknown";
}

namespace {

std::string_view TerminationMessage(SolverTermination termination, bool reachable) {
  switch (termination) {
    case SolverTermination::kConverged:
      return "the target is met to exact_tolerance";
    case SolverTermination::kGradientTolerance:
      return reachable ? "stationary point within reachable_tolerance of the target"
                       : "the target is outside the rig's reach: closest point found";
    case SolverTermination::kStepTolerance:
      return reachable ? "steps became negligible within reachable_tolerance of the target"
                       : "steps became negligible before the target was met: closest point found";
    case SolverTermination::kMaxIterations:
      return reachable ? "iteration cap hit within reachable_tolerance of the target"
                       : "iteration cap hit before the target was met";
    case SolverTermination::kDegenerateGeometry:
      return "the features are undefined at every start (degenerate control points)";
    case SolverTermination::kInvalidTarget:
      return "the target is not finite";
  }
  return "unknown";
}

}  // namespace

Status SolverOptions::Validate() const {
  if (!std::isfinite(regularization) || regularization < 0.0) {
    return Status::InvalidArgument("must be finite and >= 0", "options.regularization");
  }
  for (int i = 0; i < kNumFeatures; ++i) {
    if (!PositiveFinite(feature_scale(i))) {
      return Status::InvalidArgument("must be finite and > 0",
                                     "options.feature_scale." + std::string(kFeatureNames[i]));
    }
    if (!std::isfinite(feature_weights(i)) || feature_weights(i) < 0.0) {
      return Status::InvalidArgument("must be finite and >= 0",
                                     "options.feature_weights." + std::string(kFeatureNames[i]));
    }
  }
  if (feature_weights.maxCoeff() <= 0.0) {
    return Status::InvalidArgument("at least one feature weight must be > 0",
                                   "options.feature_weights");
  }
  if (max_iterations < 1 || max_iterations > 1000000) {
    return Status::InvalidArgument("must be in 1..1000000", "options.max_iterations");
  }
  if (max_starts < 1 || max_starts > 1000) {
    return Status::InvalidArgument("must be in 1..1000", "options.max_starts");
  }
  if (!PositiveFinite(exact_tolerance)) {
    return Status::InvalidArgument("must be finite and > 0", "options.exact_tolerance");
  }
  if (!PositiveFinite(reachable_tolerance) || reachable_tolerance < exact_tolerance) {
    return Status::InvalidArgument("must be finite and >= exact_tolerance",
                                   "options.reachable_tolerance");
  }
  if (!PositiveFinite(gradient_tolerance)) {
    return Status::InvalidArgument("must be finite and > 0", "options.gradient_tolerance");
  }
  if (!PositiveFinite(step_tolerance)) {
    return Status::InvalidArgument("must be finite and > 0", "options.step_tolerance");
  }
  for (std::size_t i = 0; i < bounds.size(); ++i) {
    const ShapeBounds& b = bounds[i];
    if (!std::isfinite(b.lower) || !std::isfinite(b.upper) || b.lower > b.upper) {
      return Status::InvalidArgument("needs finite lower <= upper",
                                     "options.bounds[" + std::to_string(i) + "]");
    }
  }
  for (const auto& [name, value] : rest_weights) {
    if (!std::isfinite(value)) {
      return Status::InvalidArgument("must be finite", "options.rest_weights." + name);
    }
  }
  return Status::Ok();
}

Result<BlendshapeSolver> BlendshapeSolver::Create(const Rig& rig, const SolverOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  if (Status s = ValidateRig(rig); !s.ok()) return Unexpected(s.WithFieldPrefix("rig"));
  BlendshapeSolver solver;
  solver.options_ = options;
  solver.up_ = RigUpAxis(rig);
  solver.scale_ = options.feature_weights.cwiseQuotient(options.feature_scale);
  solver.num_shapes_ = static_cast<int>(rig.blendshapes.size());
  const auto num_shapes = static_cast<std::size_t>(solver.num_shapes_);
  for (const Blendshape& b : rig.blendshapes) solver.shape_names_.push_back(b.name);

  int point_index[5];
  for (int i = 0; i < 5; ++i) point_index[i] = FindControlPoint(rig, kRequiredPoints[i]);

  // The active subset.
  std::vector<unsigned char> active(num_shapes, options.blendshapes.empty() ? 1 : 0);
  for (std::size_t i = 0; i < options.blendshapes.size(); ++i) {
    const std::string field = "options.blendshapes[" + std::to_string(i) + "]";
    const int b = FindBlendshape(rig, options.blendshapes[i]);
    if (b < 0) {
      return Unexpected(
          Status::NotFound("the rig has no blendshape '" + options.blendshapes[i] + "'", field));
    }
    if (active[static_cast<std::size_t>(b)]) {
      return Unexpected(Status::InvalidArgument("is listed twice", field));
    }
    active[static_cast<std::size_t>(b)] = 1;
  }
  // Tied pairs.
  std::vector<int> partner(num_shapes, -1);
  for (std::size_t i = 0; i < options.symmetric.size(); ++i) {
    const std::string field = "options.symmetric[" + std::to_string(i) + "]";
    const int a = FindBlendshape(rig, options.symmetric[i].first);
    const int b = FindBlendshape(rig, options.symmetric[i].second);
    if (a < 0 || b < 0) {
      return Unexpected(Status::NotFound(
          "the rig has no blendshape '" +
              (a < 0 ? options.symmetric[i].first : options.symmetric[i].second) + "'",
          field));
    }
    if (a == b) return Unexpected(Status::InvalidArgument("ties a shape to itself", field));
    if (!active[static_cast<std::size_t>(a)] || !active[static_cast<std::size_t>(b)]) {
      return Unexpected(
          Status::InvalidArgument("both shapes must be in options.blendshapes", field));
    }
    if (partner[static_cast<std::size_t>(a)] >= 0 || partner[static_cast<std::size_t>(b)] >= 0) {
      return Unexpected(
          Status::InvalidArgument("a shape may be in one symmetric pair only", field));
    }
    partner[static_cast<std::size_t>(a)] = b;
    partner[static_cast<std::size_t>(b)] = a;
  }
  // Per-shape bounds and rest weights.
  std::vector<double> lower(num_shapes, 0.0), upper(num_shapes, 1.0), rest(num_shapes, 0.0);
  for (std::size_t i = 0; i < options.bounds.size(); ++i) {
    const int b = FindBlendshape(rig, options.bounds[i].name);
    if (b < 0) {
      return Unexpected(
          Status::NotFound("the rig has no blendshape '" + options.bounds[i].name + "'",
                           "options.bounds[" + std::to_string(i) + "]"));
    }
    lower[static_cast<std::size_t>(b)] = options.bounds[i].lower;
    upper[static_cast<std::size_t>(b)] = options.bounds[i].upper;
  }
  for (const auto& [name, value] : options.rest_weights) {
    const int b = FindBlendshape(rig, name);
    if (b < 0) {
      return Unexpected(Status::NotFound("the rig has no blendshape '" + name + "'",
                                         "options.rest_weights." + name));
    }
    rest[static_cast<std::size_t>(b)] = value;
  }

  // Variables: one per active shape, or per tied pair (§5 "symmetric pairs").
  solver.shape_variable_.assign(num_shapes, -1);
  std::vector<std::vector<int>> members;
  for (std::size_t b = 0; b < num_shapes; ++b) {
    if (!active[b]) continue;
    const int p = partner[b];
    if (p >= 0 && solver.shape_variable_[static_cast<std::size_t>(p)] >= 0) {
      const int v = solver.shape_variable_[static_cast<std::size_t>(p)];
      solver.shape_variable_[b] = v;
      members[static_cast<std::size_t>(v)].push_back(static_cast<int>(b));
      solver.variable_names_[static_cast<std::size_t>(v)] += "~" + rig.blendshapes[b].name;
    } else {
      solver.shape_variable_[b] = static_cast<int>(members.size());
      members.push_back({static_cast<int>(b)});
      solver.variable_names_.push_back(rig.blendshapes[b].name);
    }
  }
  const auto k = static_cast<Eigen::Index>(members.size());
  if (k == 0)
    return Unexpected(Status::InvalidArgument("no blendshape to solve for", "options.blendshapes"));

  const auto stack = [&](const Eigen::Matrix3Xd& points) {
    Vector15 out;
    for (int i = 0; i < 5; ++i) out.segment<3>(3 * i) = points.col(point_index[i]);
    return out;
  };
  solver.x0_ = stack(rig.neutral);
  solver.d_.setZero(kNumPointCoordinates, k);
  solver.lower_.resize(k);
  solver.upper_.resize(k);
  solver.z0_.resize(k);
  solver.metric_.resize(k);
  for (Eigen::Index j = 0; j < k; ++j) {
    double lo = -kInf, hi = kInf, sum_rest = 0.0;
    for (int b : members[static_cast<std::size_t>(j)]) {
      const auto bi = static_cast<std::size_t>(b);
      solver.d_.col(j) += stack(rig.blendshapes[bi].deltas);
      lo = std::max(lo, lower[bi]);
      hi = std::min(hi, upper[bi]);
      sum_rest += rest[bi];
    }
    if (lo > hi) {
      return Unexpected(Status::InvalidArgument(
          "the bounds of the tied pair '" + solver.variable_names_[static_cast<std::size_t>(j)] +
              "' do not intersect",
          "options.bounds"));
    }
    const auto n = static_cast<double>(members[static_cast<std::size_t>(j)].size());
    solver.lower_(j) = lo;
    solver.upper_(j) = hi;
    solver.z0_(j) = sum_rest / n;  // the minimiser of Σ_b (z − w0_b)² over the tied shapes
    solver.metric_(j) = n;
  }
  for (const CorrectiveShape& corr : rig.correctives) {
    const int a = solver.shape_variable_[static_cast<std::size_t>(corr.shape_a)];
    const int b = solver.shape_variable_[static_cast<std::size_t>(corr.shape_b)];
    if (a < 0 || b < 0) continue;  // an inactive shape has weight 0: the term vanishes
    solver.correctives_.push_back({a, b, stack(corr.deltas)});
  }

  // Workspace.
  for (Eigen::VectorXd* v : {&solver.z_, &solver.z_best_, &solver.z_trial_, &solver.step_,
                             &solver.gradient_, &solver.dir_}) {
    v->setZero(k);
  }
  solver.jac_.setZero(3, k);
  solver.jac_trial_.setZero(3, k);
  solver.free_.assign(static_cast<std::size_t>(k), 1);
  solver.free_fit_.assign(static_cast<std::size_t>(k), 1);
  solver.rest_shape_.resize(static_cast<Eigen::Index>(num_shapes));
  for (std::size_t b = 0; b < num_shapes; ++b)
    solver.rest_shape_(static_cast<Eigen::Index>(b)) = rest[b];
  return solver;
}

SolverSummary BlendshapeSolver::MakeSummary() const {
  SolverSummary summary;
  summary.weights.setZero(num_shapes_);
  return summary;
}

bool BlendshapeSolver::Evaluate(const Eigen::VectorXd& z, const FeatureVector& target,
                                Eigen::Vector3d* r, Matrix3X* jac, FeatureVector* features) const {
  // X(w) restricted to the five feature points (§5, eq. rig).
  Vector15 x = x0_;
  const Eigen::Index k = z.size();
  for (Eigen::Index j = 0; j < k; ++j) {
    if (z(j) != 0.0) x.noalias() += z(j) * d_.col(j);
  }
  for (const Corrective& c : correctives_) x.noalias() += (z(c.a) * z(c.b)) * c.deltas;
  FeaturePoints p;
  p.upper_lip = x.segment<3>(kJacUpperLip);
  p.lower_lip = x.segment<3>(kJacLowerLip);
  p.mouth_corner = x.segment<3>(kJacMouthCorner);
  p.pupil_left = x.segment<3>(kJacPupilLeft);
  p.pupil_right = x.segment<3>(kJacPupilRight);
  FeatureJacobian jf;
  if (EvaluateFeatures(p, up_, features, jac != nullptr ? &jf : nullptr) != FeatureError::kOk) {
    return false;
  }
  *r = scale_.cwiseProduct(*features - target);
  if (!r->allFinite()) return false;
  if (jac == nullptr) return true;
  // Chain rule: d r / d z = S · d f / d X · d X / d z, where d X / d z_j = D_j plus, for a
  // corrective of variables (a, b), ΔX_c z_b on column a and ΔX_c z_a on column b.
  const FeatureJacobian jr = scale_.asDiagonal() * jf;
  for (Eigen::Index j = 0; j < k; ++j) jac->col(j).noalias() = jr * d_.col(j);
  for (const Corrective& c : correctives_) {
    const Eigen::Vector3d g = jr * c.deltas;
    jac->col(c.a) += z(c.b) * g;
    jac->col(c.b) += z(c.a) * g;
  }
  return true;
}

bool BlendshapeSolver::EvaluateResiduals(const Eigen::VectorXd& z, const FeatureVector& target,
                                         Eigen::Vector3d* residuals,
                                         Eigen::MatrixXd* jacobian) const {
  if (z.size() != num_variables()) return false;
  Matrix3X jac(3, z.size());
  FeatureVector f;
  if (!Evaluate(z, target, residuals, jacobian != nullptr ? &jac : nullptr, &f)) return false;
  if (jacobian != nullptr) *jacobian = jac;
  return true;
}

void BlendshapeSolver::Clip(Eigen::VectorXd* z) const { *z = z->cwiseMax(lower_).cwiseMin(upper_); }

double BlendshapeSolver::RestDistance2(const Eigen::VectorXd& z) const {
  return (z - z0_).cwiseAbs2().cwiseProduct(metric_).sum();
}

// Phase 1 (§5 "exact first"): bounded Levenberg–Marquardt on ½‖S(f(X(z)) − t)‖².
// With 3 residuals and k ≥ 3 variables the step is computed in the 3×3 dual form
//   δ_F = −J_Fᵀ (J_F J_Fᵀ + μI)⁻¹ r  (= −(J_FᵀJ_F + μI)⁻¹ J_Fᵀ r),
// over the free variables F (those not held at a bound by the gradient), then projected on
// the box. μ → 0 gives the minimum-norm Gauss–Newton step: quadratic convergence onto the
// manifold of exact solutions when the target is reachable.
SolverTermination BlendshapeSolver::FitPhase(const FeatureVector& target, int* iterations) {
  const Eigen::Index k = z_.size();
  Eigen::Vector3d r, r_trial;
  FeatureVector f, f_trial;
  if (!Evaluate(z_, target, &r, &jac_, &f)) return SolverTermination::kDegenerateGeometry;
  double cost = 0.5 * r.squaredNorm();
  Eigen::Matrix3d jjt = Eigen::Matrix3d::Zero();
  for (Eigen::Index j = 0; j < k; ++j) jjt.noalias() += jac_.col(j) * jac_.col(j).transpose();
  const double scale = std::max(jjt.trace() / 3.0, 1e-300);
  double mu = 1e-8 * scale;
  double nu = 2.0;
  for (int it = 0;; ++it) {
    if (r.cwiseAbs().maxCoeff() <= options_.exact_tolerance) return SolverTermination::kConverged;
    if (it >= options_.max_iterations) return SolverTermination::kMaxIterations;
    ++*iterations;
    // Free set and projected gradient.
    double projected_gradient = 0.0;
    jjt.setZero();
    for (Eigen::Index j = 0; j < k; ++j) {
      const double g = jac_.col(j).dot(r);
      gradient_(j) = g;
      const bool held = (z_(j) <= lower_(j) && g > 0.0) || (z_(j) >= upper_(j) && g < 0.0);
      free_[static_cast<std::size_t>(j)] = held ? 0 : 1;
      projected_gradient = std::max(projected_gradient,
                                    std::abs(std::clamp(z_(j) - g, lower_(j), upper_(j)) - z_(j)));
      if (!held) jjt.noalias() += jac_.col(j) * jac_.col(j).transpose();
    }
    if (projected_gradient <= options_.gradient_tolerance) {
      return SolverTermination::kGradientTolerance;
    }
    const Eigen::Vector3d y = (jjt + mu * Eigen::Matrix3d::Identity()).ldlt().solve(r);
    for (Eigen::Index j = 0; j < k; ++j) {
      step_(j) = free_[static_cast<std::size_t>(j)] ? -jac_.col(j).dot(y) : 0.0;
    }
    z_trial_ = z_ + step_;
    Clip(&z_trial_);
    step_ = z_trial_ - z_;
    Eigen::Vector3d r_model = r;
    for (Eigen::Index j = 0; j < k; ++j) r_model.noalias() += step_(j) * jac_.col(j);
    const double predicted = cost - 0.5 * r_model.squaredNorm();
    const bool ok = Evaluate(z_trial_, target, &r_trial, &jac_trial_, &f_trial);
    const double trial_cost = ok ? 0.5 * r_trial.squaredNorm() : kInf;
    const double step_norm = step_.norm();
    if (ok && trial_cost < cost) {
      const double rho =
          predicted > 0.0 ? std::clamp((cost - trial_cost) / predicted, 0.0, 1.0) : 0.0;
      mu *= std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * rho - 1.0, 3));
      mu = std::max(mu, 1e-300);
      nu = 2.0;
      z_.swap(z_trial_);
      jac_.swap(jac_trial_);
      r = r_trial;
      cost = trial_cost;
      if (step_norm <= options_.step_tolerance * (z_.norm() + options_.step_tolerance) &&
          r.cwiseAbs().maxCoeff() > options_.exact_tolerance) {
        return SolverTermination::kStepTolerance;
      }
    } else {
      mu *= nu;
      nu *= 2.0;
      if (mu > 1e30 * scale ||
          step_norm <= options_.step_tolerance * (z_.norm() + options_.step_tolerance)) {
        return SolverTermination::kStepTolerance;
      }
    }
  }
}

// Gauss–Newton (minimum-norm, bounded) restoration of f(z_trial_) = target.
bool BlendshapeSolver::RestoreFit(const FeatureVector& target, int* iterations) {
  const Eigen::Index k = z_trial_.size();
  Eigen::Vector3d r;
  FeatureVector f;
  for (int i = 0; i < 8; ++i) {
    if (!Evaluate(z_trial_, target, &r, &jac_trial_, &f)) return false;
    if (r.cwiseAbs().maxCoeff() <= options_.exact_tolerance) return true;
    ++*iterations;
    Eigen::Matrix3d jjt = Eigen::Matrix3d::Zero();
    for (Eigen::Index j = 0; j < k; ++j) {
      const double g = jac_trial_.col(j).dot(r);
      const bool held =
          (z_trial_(j) <= lower_(j) && g > 0.0) || (z_trial_(j) >= upper_(j) && g < 0.0);
      free_fit_[static_cast<std::size_t>(j)] = held ? 0 : 1;
      if (!held) jjt.noalias() += jac_trial_.col(j) * jac_trial_.col(j).transpose();
    }
    const double eps = 1e-12 * std::max(jjt.trace(), 1e-300);
    const Eigen::Vector3d y = (jjt + eps * Eigen::Matrix3d::Identity()).ldlt().solve(r);
    for (Eigen::Index j = 0; j < k; ++j) {
      if (free_fit_[static_cast<std::size_t>(j)]) z_trial_(j) -= jac_trial_.col(j).dot(y);
    }
    Clip(&z_trial_);
  }
  return Evaluate(z_trial_, target, &r, nullptr, &f) &&
         r.cwiseAbs().maxCoeff() <= options_.exact_tolerance;
}

// Phase 2 (§5 "λ and w0 only choose among the exact solutions"): projected steps toward
// z0 in the null space of the feature Jacobian, in the metric M = diag(shapes per
// variable) so that ‖w − w0‖² is what decreases:
//   δ_F = d_F − M⁻¹J_Fᵀ (J_F M⁻¹ J_Fᵀ)⁻¹ (J_F d_F + r),  d = z0 − z,
// the smallest M-norm change of d that keeps J δ = −r; variables a bound stops are
// removed from F. Each trial point is pulled back onto f = t by RestoreFit() and accepted
// only if the fit holds to exact_tolerance and the distance to z0 decreased (halving the
// step otherwise).
void BlendshapeSolver::RestPhase(const FeatureVector& target, int* iterations) {
  const Eigen::Index k = z_.size();
  Eigen::Vector3d r;
  FeatureVector f;
  double distance = RestDistance2(z_);
  for (int it = 0; it < options_.max_iterations; ++it) {
    if (!Evaluate(z_, target, &r, &jac_, &f)) return;
    ++*iterations;
    dir_ = z0_ - z_;
    for (Eigen::Index j = 0; j < k; ++j) {
      const bool held =
          (z_(j) <= lower_(j) && dir_(j) < 0.0) || (z_(j) >= upper_(j) && dir_(j) > 0.0);
      free_[static_cast<std::size_t>(j)] = held ? 0 : 1;
    }
    // Active set: solve on the free variables; a variable whose step leaves the box at once
    // is fixed at its bound and the step recomputed; otherwise the step is cut where the
    // first variable reaches its bound (ratio test).
    double alpha_max = 1.0;
    for (Eigen::Index pass = 0; pass <= 2 * k + 1; ++pass) {
      Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
      Eigen::Vector3d b = r;
      for (Eigen::Index j = 0; j < k; ++j) {
        if (!free_[static_cast<std::size_t>(j)]) continue;
        a.noalias() += (jac_.col(j) / metric_(j)) * jac_.col(j).transpose();
        b.noalias() += dir_(j) * jac_.col(j);
      }
      const double eps = 1e-12 * std::max(a.trace(), 1e-300);
      const Eigen::Vector3d y = (a + eps * Eigen::Matrix3d::Identity()).ldlt().solve(b);
      bool changed = false;
      alpha_max = 1.0;
      for (Eigen::Index j = 0; j < k; ++j) {
        if (!free_[static_cast<std::size_t>(j)]) {
          step_(j) = 0.0;
          continue;
        }
        step_(j) = dir_(j) - jac_.col(j).dot(y) / metric_(j);
        const double room = step_(j) < 0.0 ? z_(j) - lower_(j) : upper_(j) - z_(j);
        if (step_(j) != 0.0 && room <= 1e-12 * std::abs(step_(j))) {
          z_(j) = step_(j) < 0.0 ? lower_(j) : upper_(j);  // at its bound: hold it there
          free_[static_cast<std::size_t>(j)] = 0;
          changed = true;
        } else if (step_(j) != 0.0 && room < alpha_max * std::abs(step_(j))) {
          alpha_max = room / std::abs(step_(j));
        }
      }
      if (!changed) break;
    }
    bool accepted = false;
    double alpha = alpha_max;
    for (int halving = 0; halving < 30 && !accepted; ++halving, alpha *= 0.5) {
      z_trial_ = z_ + alpha * step_;
      Clip(&z_trial_);
      if (!RestoreFit(target, iterations)) continue;
      const double trial_distance = RestDistance2(z_trial_);
      if (trial_distance < distance - 1e-15 * (1.0 + distance)) {
        z_.swap(z_trial_);
        distance = trial_distance;
        accepted = true;
      }
    }
    if (!accepted) return;
  }
}

// After the starts, when no start met the target (a closest-point problem, whose minima
// often sit on faces of the box): single-variable moves of the best point to its bounds
// and quarter points, each promising one polished by FitPhase, kept when it lowers the
// cost. Deterministic; at most three sweeps.
void BlendshapeSolver::EscapePhase(const FeatureVector& target, double* best_cost,
                                   SolverTermination* best, int* iterations) {
  const Eigen::Index k = z_best_.size();
  Eigen::Vector3d r;
  FeatureVector f;
  for (int sweep = 0; sweep < 3; ++sweep) {
    bool improved = false;
    for (Eigen::Index j = 0; j < k && *best != SolverTermination::kConverged; ++j) {
      const double span = upper_(j) - lower_(j);
      for (const double fraction : {0.0, 1.0, 0.5, 0.25, 0.75}) {
        z_ = z_best_;
        const double value = lower_(j) + fraction * span;
        if (std::abs(value - z_(j)) <= 1e-9 * (1.0 + span)) continue;
        z_(j) = value;
        if (!Evaluate(z_, target, &r, nullptr, &f)) continue;
        if (0.5 * r.squaredNorm() >= *best_cost + 1e-3 * (1.0 + *best_cost)) continue;
        const SolverTermination termination = FitPhase(target, iterations);
        if (termination == SolverTermination::kDegenerateGeometry) continue;
        if (!Evaluate(z_, target, &r, nullptr, &f)) continue;
        const double cost = 0.5 * r.squaredNorm();
        if (cost < *best_cost - 1e-12 * (1.0 + *best_cost)) {
          *best_cost = cost;
          *best = termination;
          z_best_ = z_;
          improved = true;
          break;
        }
      }
    }
    if (!improved) break;
  }
}

void BlendshapeSolver::Solve(const FeatureVector& target, SolverSummary* summary) {
  summary->target = target;
  summary->iterations = 0;
  summary->starts = 0;
  if (summary->weights.size() != num_shapes_) summary->weights.setZero(num_shapes_);
  if (!target.allFinite()) {
    summary->weights.setZero();
    summary->achieved.setConstant(std::numeric_limits<double>::quiet_NaN());
    summary->residual = summary->cost = summary->max_scaled_error = kInf;
    summary->distance_to_rest = 0.0;
    summary->reachable = false;
    summary->termination = SolverTermination::kInvalidTarget;
    summary->message = TerminationMessage(summary->termination, false);
    return;
  }
  Rng rng = MakeRng(options_.seed);
  const Eigen::Index k = z_.size();
  double best_cost = kInf;
  SolverTermination best = SolverTermination::kDegenerateGeometry;
  Eigen::Vector3d r;
  FeatureVector f;
  for (int s = 0; s < options_.max_starts; ++s) {
    if (s == 0) {
      z_ = z0_;
      Clip(&z_);
    } else if (s == 1) {
      z_ = 0.5 * (lower_ + upper_);
    } else {
      for (Eigen::Index j = 0; j < k; ++j)
        z_(j) = lower_(j) + (upper_(j) - lower_(j)) * Uniform01(rng);
    }
    ++summary->starts;
    const SolverTermination termination = FitPhase(target, &summary->iterations);
    if (termination == SolverTermination::kDegenerateGeometry) continue;
    if (!Evaluate(z_, target, &r, nullptr, &f)) continue;
    const double cost = 0.5 * r.squaredNorm();
    if (cost < best_cost) {
      best_cost = cost;
      best = termination;
      z_best_ = z_;
    }
    if (termination == SolverTermination::kConverged) break;
  }
  if (best == SolverTermination::kDegenerateGeometry) {
    summary->weights.setZero();
    summary->achieved.setConstant(std::numeric_limits<double>::quiet_NaN());
    summary->residual = summary->cost = summary->max_scaled_error = kInf;
    summary->distance_to_rest = 0.0;
    summary->reachable = false;
    summary->termination = best;
    summary->message = TerminationMessage(best, false);
    return;
  }
  if (best != SolverTermination::kConverged)
    EscapePhase(target, &best_cost, &best, &summary->iterations);
  z_ = z_best_;
  if (options_.regularization > 0.0) {
    // For an unreachable target keep the closest point's features: every z with those
    // features is equally close, and phase 2 picks the one nearest w0.
    FeatureVector fit_target = target;
    if (best != SolverTermination::kConverged && Evaluate(z_, target, &r, nullptr, &f))
      fit_target = f;
    RestPhase(fit_target, &summary->iterations);
  }
  Evaluate(z_, target, &r, nullptr, &f);
  for (int b = 0; b < num_shapes_; ++b) {
    const int v = shape_variable_[static_cast<std::size_t>(b)];
    summary->weights(b) = v >= 0 ? z_(v) : 0.0;
  }
  double distance2 = 0.0;
  for (int b = 0; b < num_shapes_; ++b) {
    if (shape_variable_[static_cast<std::size_t>(b)] >= 0) {
      distance2 += (summary->weights(b) - rest_shape_(b)) * (summary->weights(b) - rest_shape_(b));
    }
  }
  summary->achieved = f;
  summary->residual = r.norm();
  summary->cost = 0.5 * r.squaredNorm();
  summary->max_scaled_error = r.cwiseAbs().maxCoeff();
  summary->distance_to_rest = std::sqrt(distance2);
  summary->reachable = summary->max_scaled_error <= options_.reachable_tolerance;
  summary->termination =
      summary->max_scaled_error <= options_.exact_tolerance ? SolverTermination::kConverged : best;
  summary->message = TerminationMessage(summary->termination, summary->reachable);
}

std::vector<std::pair<std::string, double>> BlendshapeSolver::NamedWeights(
    const SolverSummary& summary) const {
  std::vector<std::pair<std::string, double>> out;
  for (int b = 0; b < num_shapes_; ++b) {
    if (shape_variable_[static_cast<std::size_t>(b)] >= 0 && b < summary.weights.size()) {
      out.emplace_back(shape_names_[static_cast<std::size_t>(b)], summary.weights(b));
    }
  }
  return out;
}

Result<std::vector<NamedSolution>> SolveBlendshapes(const Rig& rig,
                                                    std::span<const FeatureVector> targets,
                                                    const SolverOptions& options) {
  for (std::size_t i = 0; i < targets.size(); ++i) {
    if (!targets[i].allFinite()) {
      return Unexpected(
          Status::InvalidArgument("must be finite", "targets[" + std::to_string(i) + "]"));
    }
  }
  Result<BlendshapeSolver> solver = BlendshapeSolver::Create(rig, options);
  if (!solver) return Unexpected(solver.error());
  std::vector<NamedSolution> out;
  out.reserve(targets.size());
  SolverSummary summary = solver->MakeSummary();
  for (const FeatureVector& target : targets) {
    solver->Solve(target, &summary);
    NamedSolution s;
    s.weights = solver->NamedWeights(summary);
    s.achieved = summary.achieved;
    s.residual = summary.residual;
    s.reachable = summary.reachable;
    s.iterations = summary.iterations;
    s.termination = std::string(SolverTerminationName(summary.termination));
    s.message = std::string(summary.message);
    out.push_back(std::move(s));
  }
  return out;
}

}  // namespace smiled
