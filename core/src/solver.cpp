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

#include "smiled/heap_bytes.h"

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
  for (const auto& [name, value] : rest_costs) {
    if (!PositiveFinite(value)) {
      return Status::InvalidArgument("must be finite and > 0", "options.rest_costs." + name);
    }
  }
  if (!std::isfinite(coupling) || coupling < 0.0) {
    return Status::InvalidArgument("must be finite and >= 0", "options.coupling");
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

  int point_index[6];
  for (int i = 0; i < 5; ++i) point_index[i] = FindControlPoint(rig, kRequiredPoints[i]);
  point_index[5] = FindControlPoint(rig, kMouthCornerRight);
  solver.has_right_ = point_index[5] >= 0;
  solver.num_residuals_ = options.both_corners && solver.has_right_ ? 5 : 3;
  solver.scale5_ << solver.scale_, solver.scale_.head<2>();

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
  // Softly coupled pairs (rest cost only).
  std::vector<int> coupled(num_shapes, -1);
  for (std::size_t i = 0; i < options.coupled.size(); ++i) {
    const std::string field = "options.coupled[" + std::to_string(i) + "]";
    const int a = FindBlendshape(rig, options.coupled[i].first);
    const int b = FindBlendshape(rig, options.coupled[i].second);
    if (a < 0 || b < 0) {
      return Unexpected(
          Status::NotFound("the rig has no blendshape '" +
                               (a < 0 ? options.coupled[i].first : options.coupled[i].second) + "'",
                           field));
    }
    const auto ua = static_cast<std::size_t>(a), ub = static_cast<std::size_t>(b);
    if (a == b) return Unexpected(Status::InvalidArgument("couples a shape to itself", field));
    if (!active[ua] || !active[ub]) {
      return Unexpected(
          Status::InvalidArgument("both shapes must be in options.blendshapes", field));
    }
    if (partner[ua] >= 0 || partner[ub] >= 0 || coupled[ua] >= 0 || coupled[ub] >= 0) {
      return Unexpected(
          Status::InvalidArgument("a shape may be in one symmetric or coupled pair only", field));
    }
    coupled[ua] = b;
    coupled[ub] = a;
  }
  // Per-shape bounds and rest weights.
  std::vector<double> lower(num_shapes, 0.0), upper(num_shapes, 1.0), rest(num_shapes, 0.0),
      cost(num_shapes, 1.0);
  for (const auto& [name, value] : options.rest_costs) {
    const int b = FindBlendshape(rig, name);
    if (b < 0) {
      return Unexpected(Status::NotFound("the rig has no blendshape '" + name + "'",
                                         "options.rest_costs." + name));
    }
    cost[static_cast<std::size_t>(b)] = value;
  }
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
    VectorS out = VectorS::Zero();
    for (int i = 0; i < 6; ++i) {
      if (point_index[i] >= 0) out.segment<3>(3 * i) = points.col(point_index[i]);
    }
    return out;
  };
  solver.x0_ = stack(rig.neutral);
  solver.d_.setZero(kStack, k);
  solver.lower_.resize(k);
  solver.upper_.resize(k);
  solver.z0_.resize(k);
  solver.metric_.resize(k);
  for (Eigen::Index j = 0; j < k; ++j) {
    double lo = -kInf, hi = kInf, sum_rest = 0.0, sum_cost = 0.0;
    for (int b : members[static_cast<std::size_t>(j)]) {
      const auto bi = static_cast<std::size_t>(b);
      solver.d_.col(j) += stack(rig.blendshapes[bi].deltas);
      lo = std::max(lo, lower[bi]);
      hi = std::min(hi, upper[bi]);
      sum_rest += cost[bi] * rest[bi];
      sum_cost += cost[bi];
    }
    if (lo > hi) {
      return Unexpected(Status::InvalidArgument(
          "the bounds of the tied pair '" + solver.variable_names_[static_cast<std::size_t>(j)] +
              "' do not intersect",
          "options.bounds"));
    }
    solver.lower_(j) = lo;
    solver.upper_(j) = hi;
    solver.z0_(j) = sum_rest / sum_cost;  // the minimiser of Σ_b c_b (z − w0_b)², tied shapes
    solver.metric_(j) = sum_cost;
  }
  solver.coupling_ = options.coupling;
  solver.coupled_variable_.assign(static_cast<std::size_t>(k), -1);
  for (std::size_t b = 0; b < num_shapes; ++b) {
    if (coupled[b] < 0 || options.coupling <= 0.0) continue;
    solver.coupled_variable_[static_cast<std::size_t>(solver.shape_variable_[b])] =
        solver.shape_variable_[static_cast<std::size_t>(coupled[b])];
  }
  for (const CorrectiveShape& corr : rig.correctives) {
    const int a = solver.shape_variable_[static_cast<std::size_t>(corr.shape_a)];
    const int b = solver.shape_variable_[static_cast<std::size_t>(corr.shape_b)];
    if (a < 0 || b < 0) continue;  // an inactive shape has weight 0: the term vanishes
    const VectorS deltas = stack(corr.deltas);
    if (deltas.isZero(0.0)) continue;  // moves no feature point: no term of the features
    solver.correctives_.push_back({a, b, deltas, MouthRows(deltas)});
  }
  solver.d_mouth_.resize(kMouthRows, k);
  for (Eigen::Index j = 0; j < k; ++j) solver.d_mouth_.col(j) = MouthRows(solver.d_.col(j));
  // Live: the fit sees it (solver.h), or the rest cost couples it to one the fit sees.
  std::vector<unsigned char> seen(static_cast<std::size_t>(k), 0);
  for (Eigen::Index j = 0; j < k; ++j) {
    seen[static_cast<std::size_t>(j)] = solver.d_.col(j).isZero(0.0) ? 0 : 1;
  }
  for (const Corrective& c : solver.correctives_) {
    seen[static_cast<std::size_t>(c.a)] = seen[static_cast<std::size_t>(c.b)] = 1;
  }
  for (Eigen::Index j = 0; j < k; ++j) {
    const auto uj = static_cast<std::size_t>(j);
    const int p = solver.coupled_variable_[uj];
    (seen[uj] != 0 || p >= 0 ? solver.live_ : solver.dead_).push_back(static_cast<int>(j));
    if (seen[uj] == 0 && p >= 0 && seen[static_cast<std::size_t>(p)] == 0) {
      solver.unseen_pairs_.push_back(static_cast<int>(j));
    }
  }
  solver.PrepareDeadRest();

  // Workspace.
  for (Eigen::VectorXd* v : {&solver.z_, &solver.z_best_, &solver.z_trial_, &solver.z_clamp_,
                             &solver.step_, &solver.gradient_, &solver.dir_, &solver.hinv_g_}) {
    v->setZero(k);
  }
  solver.jac_.setZero(5, k);
  solver.jac_trial_.setZero(5, k);
  solver.w_.setZero(5, k);
  solver.free_.assign(static_cast<std::size_t>(k), 1);
  solver.free_fit_.assign(static_cast<std::size_t>(k), 1);
  solver.rest_shape_.resize(static_cast<Eigen::Index>(num_shapes));
  for (std::size_t b = 0; b < num_shapes; ++b)
    solver.rest_shape_(static_cast<Eigen::Index>(b)) = rest[b];
  solver.PrepareReachProof();
  return solver;
}

std::size_t BlendshapeSolver::HeapBytes() const {
  using smiled::HeapBytes;
  const SolverOptions& o = options_;
  std::size_t bytes = HeapBytes(o.blendshapes) + HeapBytes(o.symmetric) +
                      HeapBytes(o.rest_weights) + HeapBytes(o.rest_costs) + HeapBytes(o.coupled) +
                      o.bounds.capacity() * sizeof(ShapeBounds);
  for (const ShapeBounds& b : o.bounds) bytes += HeapBytes(b.name);
  bytes += HeapBytes(d_) + HeapBytes(d_mouth_) + correctives_.capacity() * sizeof(Corrective);
  for (const Eigen::VectorXd* v : {&lower_, &upper_, &z0_, &metric_, &z_, &z_best_, &z_trial_,
                                   &z_clamp_, &step_, &gradient_, &dir_, &hinv_g_, &rest_shape_}) {
    bytes += HeapBytes(*v);
  }
  bytes += HeapBytes(jac_) + HeapBytes(jac_trial_) + HeapBytes(w_) + HeapBytes(form_) +
           HeapBytes(form_corrective_);
  bytes += HeapBytes(coupled_variable_) + HeapBytes(live_) + HeapBytes(dead_) +
           HeapBytes(unseen_pairs_) + HeapBytes(dead_rest_) + HeapBytes(shape_variable_) +
           HeapBytes(shape_names_) + HeapBytes(variable_names_) + HeapBytes(free_) +
           HeapBytes(free_fit_);
  return bytes;
}

SolverSummary BlendshapeSolver::MakeSummary() const {
  SolverSummary summary;
  summary.weights.setZero(num_shapes_);
  return summary;
}

BlendshapeSolver::Vector5 BlendshapeSolver::FitTarget(const FeatureVector& target,
                                                      const SideTargets& sides) {
  Vector5 t;
  t << target, target.head<2>();
  if (sides.left) t.head<2>() << sides.left->lip_corner_angle, sides.left->lip_corner_extension;
  if (sides.right) {
    t.tail<2>() << sides.right->lip_corner_angle, sides.right->lip_corner_extension;
  }
  return t;
}

BlendshapeSolver::VectorMouth BlendshapeSolver::MouthRows(const VectorS& s) {
  VectorMouth out;
  out << s.head<9>(), s.segment<3>(kStackCornerRight);
  return out;
}

template <int M>
bool BlendshapeSolver::Evaluate(const Eigen::VectorXd& z, const Vector5& target,
                                Eigen::Matrix<double, M, 1>* r, Matrix5X* jac,
                                Vector5* features) const {
  static_assert(M == 3 || M == 5);
  if (frame_fixed_) return EvaluateInFrame<M>(z, target, r, jac, features);
  // X(w) restricted to the feature points (§5, eq. rig).
  // Only the points read: the left-corner fit skips C_r (N = 15 of the 18 coordinates).
  constexpr int N = M == 5 ? kStack : kNumPointCoordinates;
  Eigen::Matrix<double, N, 1> x = x0_.template head<N>();
  for (const int j : live_) {
    if (z(j) != 0.0) x.noalias() += z(j) * d_.col(j).template head<N>();
  }
  for (const Corrective& c : correctives_) {
    x.noalias() += (z(c.a) * z(c.b)) * c.deltas.template head<N>();
  }
  FeaturePoints p;
  p.upper_lip = x.template segment<3>(kJacUpperLip);
  p.lower_lip = x.template segment<3>(kJacLowerLip);
  p.mouth_corner = x.template segment<3>(kJacMouthCorner);
  p.pupil_left = x.template segment<3>(kJacPupilLeft);
  p.pupil_right = x.template segment<3>(kJacPupilRight);
  FeatureVector f;
  FeatureJacobian jl, jr;
  if (EvaluateFeatures(p, up_, &f, jac != nullptr ? &jl : nullptr) != FeatureError::kOk) {
    return false;
  }
  features->head<3>() = f;
  features->tail<2>().setZero();
  if constexpr (M == 5) {
    // The right corner, mirrored (issue 20; features.h EvaluateSideFeatures).
    p.mouth_corner = x.template segment<3>(kStackCornerRight);
    if (EvaluateSideFeatures(p, MouthSide::kRight, up_, &f, jac != nullptr ? &jr : nullptr) !=
        FeatureError::kOk) {
      return false;
    }
    features->tail<2>() = f.head<2>();
  }
  *r = scale5_.head<M>().cwiseProduct(features->head<M>() - target.head<M>());
  if (!r->allFinite()) return false;
  if (jac == nullptr) return true;
  // Chain rule: d r / d z = S · d f / d X · d X / d z, where d X / d z_j = D_j plus, for a
  // corrective of variables (a, b), ΔX_c z_b on column a and ΔX_c z_a on column b.
  Eigen::Matrix<double, M, N> js = Eigen::Matrix<double, M, N>::Zero();
  js.template topLeftCorner<3, kNumPointCoordinates>() = jl;
  if constexpr (M == 5) {
    // Rows angle_R, ext_R: U, L and the pupils as they are; the corner column is C_r.
    js.template block<2, 6>(3, kJacUpperLip) = jr.template block<2, 6>(0, kJacUpperLip);
    js.template block<2, 6>(3, kJacPupilLeft) = jr.template block<2, 6>(0, kJacPupilLeft);
    js.template block<2, 3>(3, kStackCornerRight) = jr.template block<2, 3>(0, kJacMouthCorner);
  }
  js = scale5_.head<M>().asDiagonal() * js;
  // A dead variable's column (header) stays zero: jac comes zeroed there.
  for (const int j : live_) {
    jac->col(j).template head<M>().noalias() = js * d_.col(j).template head<N>();
  }
  for (const Corrective& c : correctives_) {
    const Eigen::Matrix<double, M, 1> g = js * c.deltas.template head<N>();
    jac->col(c.a).template head<M>() += z(c.b) * g;
    jac->col(c.b).template head<M>() += z(c.a) * g;
  }
  return true;
}

// No variable moves a pupil (PrepareReachProof): the pupils stay at X0's, so the features
// need U, L, C (and C_r) alone, measured in the frames computed once, and their Jacobian has
// no pupil columns. The same operations as Evaluate on those rows (which add exact zeros on
// the others): the same features; the Jacobian's sums skip the zero terms.
template <int M>
bool BlendshapeSolver::EvaluateInFrame(const Eigen::VectorXd& z, const Vector5& target,
                                       Eigen::Matrix<double, M, 1>* r, Matrix5X* jac,
                                       Vector5* features) const {
  constexpr int R = M == 5 ? kMouthRows : 9;  // the rows read: U, L, C (and C_r)
  Eigen::Matrix<double, R, 1> x = MouthRows(x0_).template head<R>();
  for (const int j : live_) {
    if (z(j) != 0.0) x.noalias() += z(j) * d_mouth_.col(j).template head<R>();
  }
  for (const Corrective& c : correctives_) {
    x.noalias() += (z(c.a) * z(c.b)) * c.mouth.template head<R>();
  }
  FeaturePoints p;
  p.upper_lip = x.template segment<3>(kJacUpperLip);
  p.lower_lip = x.template segment<3>(kJacLowerLip);
  p.mouth_corner = x.template segment<3>(kJacMouthCorner);
  FeatureVector f;
  FeatureJacobian jl, jr;
  if (EvaluateFeaturesInFrame(p, frame_left_, &f, jac != nullptr ? &jl : nullptr) !=
      FeatureError::kOk) {
    return false;
  }
  features->head<3>() = f;
  features->tail<2>().setZero();
  if constexpr (M == 5) {
    p.mouth_corner = x.template segment<3>(9);
    if (!frame_right_ok_ ||
        EvaluateFeaturesInFrame(p, frame_right_, &f, jac != nullptr ? &jr : nullptr) !=
            FeatureError::kOk) {
      return false;
    }
    features->tail<2>() = f.head<2>();
  }
  *r = scale5_.head<M>().cwiseProduct(features->head<M>() - target.head<M>());
  if (!r->allFinite()) return false;
  if (jac == nullptr) return true;
  // The chain rule of Evaluate on the rows read.
  Eigen::Matrix<double, M, R> js = Eigen::Matrix<double, M, R>::Zero();
  js.template topLeftCorner<3, 9>() = jl.template leftCols<9>();
  if constexpr (M == 5) {
    js.template block<2, 6>(3, kJacUpperLip) = jr.template block<2, 6>(0, kJacUpperLip);
    js.template block<2, 3>(3, 9) = jr.template block<2, 3>(0, kJacMouthCorner);
  }
  js = scale5_.head<M>().asDiagonal() * js;
  for (const int j : live_) {
    const auto d = d_mouth_.col(j);
    if constexpr (M == 5) {
      // js's zero blocks skipped: the left rows do not read C_r, the right ones not C.
      jac->col(j).template head<3>().noalias() =
          js.template topLeftCorner<3, 9>() * d.template head<9>();
      jac->col(j).template segment<2>(3).noalias() =
          js.template block<2, 6>(3, 0) * d.template head<6>() +
          js.template block<2, 3>(3, 9) * d.template tail<3>();
    } else {
      jac->col(j).template head<M>().noalias() = js * d.template head<R>();
    }
  }
  for (const Corrective& c : correctives_) {
    const Eigen::Matrix<double, M, 1> g = js * c.mouth.template head<R>();
    jac->col(c.a).template head<M>() += z(c.b) * g;
    jac->col(c.b).template head<M>() += z(c.a) * g;
  }
  return true;
}

bool BlendshapeSolver::EvaluateResiduals(const Eigen::VectorXd& z, const FeatureVector& target,
                                         Eigen::VectorXd* residuals, Eigen::MatrixXd* jacobian,
                                         const SideTargets& sides) const {
  if (z.size() != num_variables()) return false;
  Matrix5X jac = Matrix5X::Zero(5, z.size());
  Vector5 f;
  const Vector5 t = FitTarget(target, sides);
  bool ok = false;
  if (num_residuals_ == 5) {
    Vector5 r;
    ok = Evaluate<5>(z, t, &r, jacobian != nullptr ? &jac : nullptr, &f);
    *residuals = r;
  } else {
    Eigen::Vector3d r;
    ok = Evaluate<3>(z, t, &r, jacobian != nullptr ? &jac : nullptr, &f);
    *residuals = r;
  }
  if (ok && jacobian != nullptr) *jacobian = jac.topRows(num_residuals_);
  return ok;
}

void BlendshapeSolver::Clip(Eigen::VectorXd* z) const { *z = z->cwiseMax(lower_).cwiseMin(upper_); }

// Phase 1 (§5 "exact first"): bounded Levenberg–Marquardt on ½‖S(f(X(z)) − t)‖².
// With M residuals (3, or 5 with both corners) and k ≥ M variables the step is computed in
// the M×M dual form
//   δ_F = −J_Fᵀ (J_F J_Fᵀ + μI)⁻¹ r  (= −(J_FᵀJ_F + μI)⁻¹ J_Fᵀ r),
// over the free variables F (those not held at a bound by the gradient), then projected on
// the box. μ → 0 gives the minimum-norm Gauss–Newton step: quadratic convergence onto the
// manifold of exact solutions when the target is reachable.
template <int M>
SolverTermination BlendshapeSolver::FitPhase(const Vector5& target, int* iterations,
                                             double* final_cost) {
  using VecM = Eigen::Matrix<double, M, 1>;
  using MatM = Eigen::Matrix<double, M, M>;
  VecM r, r_trial;
  Vector5 f, f_trial;
  if (!Evaluate<M>(z_, target, &r, &jac_, &f)) return SolverTermination::kDegenerateGeometry;
  double cost = 0.5 * r.squaredNorm();
  // Every return below leaves z_ where r (and cost) were evaluated.
  const auto end = [&](SolverTermination t) {
    *final_cost = cost;
    return t;
  };
  MatM jjt = MatM::Zero();
  for (const int j : live_) {
    jjt.noalias() += jac_.col(j).template head<M>() * jac_.col(j).template head<M>().transpose();
  }
  // A dead variable (solver.h) has gradient 0, is free and does not move.
  for (const int j : dead_) {
    gradient_(j) = 0.0;
    free_[static_cast<std::size_t>(j)] = 1;
    step_(j) = 0.0;
  }
  const double scale = std::max(jjt.trace() / M, 1e-300);
  double mu = 1e-8 * scale;
  double nu = 2.0;
  for (int it = 0;; ++it) {
    if (r.cwiseAbs().maxCoeff() <= options_.exact_tolerance)
      return end(SolverTermination::kConverged);
    if (it >= options_.max_iterations) return end(SolverTermination::kMaxIterations);
    ++*iterations;
    // Free set and projected gradient.
    double projected_gradient = 0.0;
    jjt.setZero();
    for (const int j : live_) {
      const auto col = jac_.col(j).template head<M>();
      const double g = col.dot(r);
      gradient_(j) = g;
      const bool held = (z_(j) <= lower_(j) && g > 0.0) || (z_(j) >= upper_(j) && g < 0.0);
      free_[static_cast<std::size_t>(j)] = held ? 0 : 1;
      projected_gradient = std::max(projected_gradient,
                                    std::abs(std::clamp(z_(j) - g, lower_(j), upper_(j)) - z_(j)));
      if (!held) jjt.noalias() += col * col.transpose();
    }
    if (projected_gradient <= options_.gradient_tolerance) {
      return end(SolverTermination::kGradientTolerance);
    }
    const VecM y = (jjt + mu * MatM::Identity()).ldlt().solve(r);
    for (const int j : live_) {
      step_(j) = free_[static_cast<std::size_t>(j)] ? -jac_.col(j).template head<M>().dot(y) : 0.0;
    }
    z_trial_ = z_ + step_;
    Clip(&z_trial_);
    step_ = z_trial_ - z_;
    VecM r_model = r;
    for (const int j : live_) {
      r_model.noalias() += step_(j) * jac_.col(j).template head<M>();
    }
    const double predicted = cost - 0.5 * r_model.squaredNorm();
    const bool ok = Evaluate<M>(z_trial_, target, &r_trial, &jac_trial_, &f_trial);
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
        return end(SolverTermination::kStepTolerance);
      }
    } else {
      mu *= nu;
      nu *= 2.0;
      if (mu > 1e30 * scale ||
          step_norm <= options_.step_tolerance * (z_.norm() + options_.step_tolerance)) {
        return end(SolverTermination::kStepTolerance);
      }
    }
  }
}

// After the starts, when no start met the target (a closest-point problem, whose minima
// often sit on faces of the box): single-variable moves of the best point to its bounds
// and quarter points, each promising one polished by FitPhase, kept when it lowers the
// cost. Deterministic; at most three sweeps.
template <int M>
void BlendshapeSolver::EscapePhase(const Vector5& target, double* best_cost,
                                   SolverTermination* best, int* iterations) {
  Eigen::Matrix<double, M, 1> r;
  Vector5 f;
  for (int sweep = 0; sweep < 3; ++sweep) {
    bool improved = false;
    // Not the dead variables (solver.h): moving one leaves the cost as it is, and its
    // "polish" only restarted the fit from the same live point, so the answer depended on
    // how many shapes the rig had that move nothing.
    for (const int j : live_) {
      if (*best == SolverTermination::kConverged) break;
      const double span = upper_(j) - lower_(j);
      for (const double fraction : {0.0, 1.0, 0.5, 0.25, 0.75}) {
        z_ = z_best_;
        const double value = lower_(j) + fraction * span;
        if (std::abs(value - z_(j)) <= 1e-9 * (1.0 + span)) continue;
        z_(j) = value;
        if (!Evaluate<M>(z_, target, &r, nullptr, &f)) continue;
        if (0.5 * r.squaredNorm() >= *best_cost + 1e-3 * (1.0 + *best_cost)) continue;
        double cost = kInf;
        const SolverTermination termination = FitPhase<M>(target, iterations, &cost);
        if (termination == SolverTermination::kDegenerateGeometry) continue;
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
  Solve(target, SideTargets{}, summary);
}

void BlendshapeSolver::Solve(const FeatureVector& target, const SideTargets& sides,
                             SolverSummary* summary, SolveEffort effort) {
  summary->target = target;
  summary->iterations = 0;
  summary->starts = 0;
  summary->both_corners = num_residuals_ == 5;
  summary->achieved_right.setConstant(std::numeric_limits<double>::quiet_NaN());
  if (summary->weights.size() != num_shapes_) summary->weights.setZero(num_shapes_);
  const Vector5 t = FitTarget(target, sides);
  if (!t.allFinite()) {
    summary->weights.setZero();
    summary->achieved.setConstant(std::numeric_limits<double>::quiet_NaN());
    summary->residual = summary->cost = summary->max_scaled_error = kInf;
    summary->distance_to_rest = 0.0;
    summary->reachable = false;
    summary->termination = SolverTermination::kInvalidTarget;
    summary->message = TerminationMessage(summary->termination, false);
    return;
  }
  if (num_residuals_ == 5) {
    SolveWith<5>(t, summary, effort);
  } else {
    SolveWith<3>(t, summary, effort);
  }
}

template <int M>
void BlendshapeSolver::SolveWith(const Vector5& target, SolverSummary* summary,
                                 SolveEffort effort) {
  Rng rng = MakeRng(options_.seed);
  double best_cost = kInf;
  SolverTermination best = SolverTermination::kDegenerateGeometry;
  Eigen::Matrix<double, M, 1> r;
  Vector5 f;
  for (int s = 0; s < options_.max_starts; ++s) {
    if (s == 0) {
      z_ = z0_;
      Clip(&z_);
    } else if (s == 1) {
      z_ = 0.5 * (lower_ + upper_);
    } else {
      // Seeded points of the box. Every variable draws, a dead one too (solver.h): drawing
      // the live ones alone would make the starts independent of the rig's dead shapes, but
      // measured on 400 facecap targets it lost a better basin on 12 unreachable ones
      // (residual +0.052 in all) and gained nothing above 1e-9.
      for (Eigen::Index j = 0; j < z_.size(); ++j)
        z_(j) = lower_(j) + (upper_(j) - lower_(j)) * Uniform01(rng);
    }
    ++summary->starts;
    double cost = kInf;
    const SolverTermination termination = FitPhase<M>(target, &summary->iterations, &cost);
    if (termination == SolverTermination::kDegenerateGeometry) continue;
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
  // A screened solve ends at the starts when none of them came near the target.
  const bool screened_out = effort == SolveEffort::kScreen &&
                            best != SolverTermination::kConverged &&
                            Evaluate<M>(z_best_, target, &r, nullptr, &f) &&
                            r.cwiseAbs().maxCoeff() > options_.reachable_tolerance;
  if (best != SolverTermination::kConverged && !screened_out)
    EscapePhase<M>(target, &best_cost, &best, &summary->iterations);
  z_ = z_best_;
  // A dead variable (solver.h) moves no feature point: every value fits equally, so it is
  // the rest weight, what the rest cost picks (when λ > 0) and what a player expects of a
  // brow the target says nothing about. The starts and EscapePhase may have moved it.
  for (const int j : dead_) z_(j) = dead_rest_(j);
  if (options_.regularization > 0.0 && !screened_out) {
    // For an unreachable target keep the closest point's features: every z with those
    // features is equally close, and phase 2 picks the one nearest w0.
    Vector5 fit_target = target;
    if (best != SolverTermination::kConverged && Evaluate<M>(z_, target, &r, nullptr, &f))
      fit_target.head<M>() = f.head<M>();
    RestPhase<M>(fit_target, &summary->iterations);
  }
  // A coupled pair the fit cannot see at its rest weight (the rest phase, when it runs, may
  // stop before it gets there; the features do not depend on it).
  for (const int j : unseen_pairs_) z_(j) = dead_rest_(j);
  const bool defined = Evaluate<M>(z_, target, &r, nullptr, &f);
  if (has_right_) {
    // The right corner as well, whether or not it was fitted (a report, not a residual);
    // a five-residual fit has just evaluated it.
    Vector5 both = f;
    Vector5 r5;
    if (M == 5 ? defined : Evaluate<5>(z_, target, &r5, nullptr, &both)) {
      summary->achieved_right << both(3), both(4), both(kDentalShow);
    }
  }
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
  summary->achieved = f.head<3>();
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
    s.achieved_right = summary.achieved_right;
    s.residual = summary.residual;
    s.reachable = summary.reachable;
    s.iterations = summary.iterations;
    s.termination = std::string(SolverTerminationName(summary.termination));
    s.message = std::string(summary.message);
    out.push_back(std::move(s));
  }
  return out;
}

// Evaluate<M> is also used by the rest phase (solver_rest.cpp).
template bool BlendshapeSolver::Evaluate<3>(const Eigen::VectorXd&, const Vector5&,
                                            Eigen::Matrix<double, 3, 1>*, Matrix5X*,
                                            Vector5*) const;
template bool BlendshapeSolver::Evaluate<5>(const Eigen::VectorXd&, const Vector5&,
                                            Eigen::Matrix<double, 5, 1>*, Matrix5X*,
                                            Vector5*) const;

}  // namespace smiled
