// The reach proof of the blendshape solve (smiled/solver.h, ProvablyUnreachable): a
// screened stage that no weights in its box can bring within reachable_tolerance of the
// target is known to be screened out before its starts run (issue 17, the rig-smile
// runtime call).
//
// With the pupils fixed, x̂, ŷ and IPD (features.h, DESIGN §2) are constants, and
//   y(z) = y0 + Σ_j a_j z_j + Σ_c a_c z_a(c) z_b(c)                    (§5, eq. rig)
// for the in-frame coordinates y = (v·x̂, v·ŷ, d·x̂, d·ŷ, v_r·(−x̂), v_r·ŷ) of v = C − M,
// d = U − L and the mirrored right corner v_r = C_r − M. Two proofs use this.
//
// 1. Intervals. Over a box each linear term has the exact range of its endpoints and each
//    product the range of its four corner products. hypot over a rectangle is smallest at
//    the point nearest the origin and largest at the farthest corner; atan2 over a
//    rectangle that neither holds the origin nor meets the cut (y_x < 0, y_y = 0) is
//    continuous and extreme at corners (the extreme rays through the origin touch a convex
//    set at its vertices). A residual whose interval misses ±tol rules the box out.
// 2. A separating plane. The residuals are within ±tol exactly when y lies in
//    T = (sector of the left corner) × (ring of dental show) × (sector of the right
//    corner), in polar form: angle within tol / S_angle, radius IPD (t ± tol / S).
//    The image Y of the box is a zonotope (each corrective a generator of its own, its
//    weight the product's interval: a superset). If n·y > n·t for all y in Y and t in
//    conv T, no z reaches the target. min over Y of n·y is exact (each generator at the
//    bound its sign picks), max over conv T is the support of each sector (the angle
//    nearest n's, the radius its cosine picks) and of the disk; so the check is exact up
//    to rounding, whatever found n. n is the minimum-norm point of Y − conv T, from
//    Wolfe's algorithm (1976) with that support as its linear oracle; a few dozen steps.
// Both widen every bound outward by 1e-9 of the magnitudes involved: Evaluate() and these
// bounds each round at about 1e-16 per operation over a few dozen operations.
//
// Eigen's malloc guard is compiled in, as in solver.cpp.
#ifndef EIGEN_RUNTIME_NO_MALLOC
#define EIGEN_RUNTIME_NO_MALLOC
#endif

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include <Eigen/LU>

#include "smiled/solver.h"

namespace smiled {
namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;
constexpr double kWiden = 1e-9;  // outward widening, relative (header comment)
// Coordinate forms: rows of form0_ / form_ / form_corrective_.
constexpr int kVxLeft = 0, kVyLeft = 1, kDx = 2, kDy = 3, kVxRight = 4, kVyRight = 5;
constexpr int kMagnitude = 6;
constexpr int kMaxMajorSteps = 40;  // Wolfe's major cycles before giving up
constexpr int kCorral = 8;          // at most dim + 2 points of Y − conv T at a time

using Vector6 = Eigen::Matrix<double, 6, 1>;

struct Interval {
  double lo = 0.0;
  double hi = 0.0;
};

Interval Widen(Interval a, double by) { return {a.lo - by, a.hi + by}; }

// hypot over the rectangle a × b.
Interval Hypot(Interval a, Interval b) {
  const auto gap = [](Interval x) { return x.lo > 0.0 ? x.lo : (x.hi < 0.0 ? -x.hi : 0.0); };
  const auto far = [](Interval x) { return std::max(-x.lo, x.hi); };
  return {std::hypot(gap(a), gap(b)), std::hypot(far(a), far(b))};
}

// atan2(y, x) in degrees over the rectangle x × y (the origin itself excluded: the
// features are undefined there).
Interval Atan2Degrees(Interval y, Interval x) {
  if (x.lo < 0.0 && y.lo <= 0.0 && y.hi >= 0.0) return {-180.0, 180.0};  // the cut, or 0
  Interval out{std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
  for (const double cy : {y.lo, y.hi}) {
    for (const double cx : {x.lo, x.hi}) {
      const double a = std::atan2(cy, cx) * kRadToDeg;
      out.lo = std::min(out.lo, a);
      out.hi = std::max(out.hi, a);
    }
  }
  return out;
}

// A corner's target set in polar form: angles mid ± half (radians), radii [r_lo, r_hi].
struct Sector {
  double mid = 0.0, half = 0.0, r_lo = 0.0, r_hi = 0.0;
};

// The point of the sector's convex hull farthest along n (its support point).
Eigen::Vector2d SectorSupport(const Sector& s, const Eigen::Vector2d& n) {
  if (n.isZero(0.0)) return s.r_hi * Eigen::Vector2d(std::cos(s.mid), std::sin(s.mid));
  const double offset = std::remainder(std::atan2(n.y(), n.x()) - s.mid, 2.0 * std::numbers::pi);
  const double clamped = std::clamp(offset, -s.half, s.half);
  const double angle = s.mid + clamped;
  const double r = std::cos(offset - clamped) >= 0.0 ? s.r_hi : s.r_lo;
  return r * Eigen::Vector2d(std::cos(angle), std::sin(angle));
}

}  // namespace

void BlendshapeSolver::PrepareReachProof() {
  const Eigen::Index k = d_.cols();
  form_.setZero(7, k);
  form_corrective_.setZero(7, static_cast<Eigen::Index>(correctives_.size()));
  frame_fixed_ = false;
  // Fixed frame: no variable and no corrective moves a pupil.
  const auto moves_pupils = [](const VectorS& deltas) {
    return !deltas.segment<6>(kJacPupilLeft).isZero(0.0);
  };
  for (Eigen::Index j = 0; j < k; ++j) {
    if (moves_pupils(d_.col(j))) return;
  }
  for (const Corrective& c : correctives_) {
    if (moves_pupils(c.deltas)) return;
  }
  // The frame EvaluateFeatures() measures in.
  if (!up_.allFinite() || !x0_.allFinite()) return;
  FeatureFrame frame;
  if (ComputeFeatureFrame(x0_.segment<3>(kJacPupilLeft), x0_.segment<3>(kJacPupilRight), up_,
                          &frame) != FeatureError::kOk) {
    return;
  }
  const Eigen::Vector3d &x = frame.x, &y = frame.y;
  const double ipd = frame.ipd;
  // The six coordinates of a stacked point vector (or of its deltas: the same linear map).
  const auto forms = [&](const VectorS& s) {
    Eigen::Matrix<double, 7, 1> out;
    const Eigen::Vector3d m = 0.5 * (s.segment<3>(kJacUpperLip) + s.segment<3>(kJacLowerLip));
    const Eigen::Vector3d v = s.segment<3>(kJacMouthCorner) - m;
    const Eigen::Vector3d d = s.segment<3>(kJacUpperLip) - s.segment<3>(kJacLowerLip);
    const Eigen::Vector3d vr = s.segment<3>(kStackCornerRight) - m;
    out << v.dot(x), v.dot(y), d.dot(x), d.dot(y), -vr.dot(x), vr.dot(y), s.cwiseAbs().maxCoeff();
    return out;
  };
  form0_ = forms(x0_);
  for (Eigen::Index j = 0; j < k; ++j) form_.col(j) = forms(d_.col(j));
  for (std::size_t c = 0; c < correctives_.size(); ++c) {
    form_corrective_.col(static_cast<Eigen::Index>(c)) = forms(correctives_[c].deltas);
  }
  if (num_residuals_ == 3) {  // the right corner is not fitted: its pair stays 0
    form0_.segment<2>(kVxRight).setZero();
    form_.middleRows<2>(kVxRight).setZero();
    form_corrective_.middleRows<2>(kVxRight).setZero();
  }
  frame_ipd_ = ipd;
  frame_left_ = frame;
  frame_right_ok_ =
      ComputeFeatureFrame(x0_.segment<3>(kJacPupilRight), x0_.segment<3>(kJacPupilLeft), up_,
                          &frame_right_) == FeatureError::kOk;
  frame_fixed_ = true;
}

bool BlendshapeSolver::EncloseBox(const Vector5& target, const Eigen::VectorXd& lower,
                                  const Eigen::VectorXd& upper, ResidualEnclosure* out) const {
  // The coordinate forms over the box, and the largest coordinate magnitude there.
  std::array<Interval, 6> q;
  for (int i = 0; i < 6; ++i) q[static_cast<std::size_t>(i)] = {form0_(i), form0_(i)};
  double magnitude = form0_(kMagnitude);
  const auto add = [&](const auto& coefficients, Interval w) {
    for (int i = 0; i < 6; ++i) {
      const double c = coefficients(i);
      Interval& qi = q[static_cast<std::size_t>(i)];
      qi.lo += c >= 0.0 ? c * w.lo : c * w.hi;
      qi.hi += c >= 0.0 ? c * w.hi : c * w.lo;
    }
    magnitude += coefficients(kMagnitude) * std::max(-w.lo, w.hi);
  };
  for (Eigen::Index j = 0; j < form_.cols(); ++j) add(form_.col(j), {lower(j), upper(j)});
  for (std::size_t c = 0; c < correctives_.size(); ++c) {
    const Interval a{lower(correctives_[c].a), upper(correctives_[c].a)};
    const Interval b{lower(correctives_[c].b), upper(correctives_[c].b)};
    const double p[4] = {a.lo * b.lo, a.lo * b.hi, a.hi * b.lo, a.hi * b.hi};
    add(form_corrective_.col(static_cast<Eigen::Index>(c)),
        {*std::min_element(p, p + 4), *std::max_element(p, p + 4)});
  }
  for (Interval& qi : q) qi = Widen(qi, kWiden * (1.0 + magnitude));
  // The features (§2), then the residuals S (f − t).
  std::array<Interval, 5> f;
  f[0] = Atan2Degrees(q[kVyLeft], q[kVxLeft]);
  const Interval ext_left = Hypot(q[kVxLeft], q[kVyLeft]);
  const Interval dental = Hypot(q[kDx], q[kDy]);
  f[1] = {ext_left.lo / frame_ipd_, ext_left.hi / frame_ipd_};
  f[2] = {dental.lo / frame_ipd_, dental.hi / frame_ipd_};
  const int m = num_residuals_;
  if (m == 5) {
    f[3] = Atan2Degrees(q[kVyRight], q[kVxRight]);
    const Interval ext_right = Hypot(q[kVxRight], q[kVyRight]);
    f[4] = {ext_right.lo / frame_ipd_, ext_right.hi / frame_ipd_};
  }
  for (int i = 0; i < m; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    const Interval fi = Widen(f[ui], kWiden * (1.0 + std::max(-f[ui].lo, f[ui].hi)));
    const double s = scale5_(i);  // >= 0
    out->lower[ui] = s * (fi.lo - target(i));
    out->upper[ui] = s * (fi.hi - target(i));
  }
  return true;
}

bool BlendshapeSolver::EncloseResiduals(const FeatureVector& target, const SideTargets& sides,
                                        const Eigen::VectorXd& lower, const Eigen::VectorXd& upper,
                                        ResidualEnclosure* out) const {
  const Vector5 t = FitTarget(target, sides);
  if (!frame_fixed_ || !t.allFinite() || lower.size() != num_variables() ||
      upper.size() != num_variables()) {
    return false;
  }
  return EncloseBox(t, lower, upper, out);
}

bool BlendshapeSolver::Separate(const Vector5& target) const {
  // conv T (header comment), widened outward.
  const double tol = options_.reachable_tolerance;
  if (scale5_.head(num_residuals_).minCoeff() <= 0.0) return false;  // an unbounded T
  const auto half = [&](int i) {
    const double h = tol / scale5_(i);
    return h + kWiden * (1.0 + h + std::abs(target(i)));
  };
  const auto sector = [&](int angle, int extension) {
    const double a = half(angle) / kRadToDeg, e = half(extension);
    return Sector{target(angle) / kRadToDeg, std::min(a, std::numbers::pi),
                  std::max(0.0, frame_ipd_ * (target(extension) - e)),
                  frame_ipd_ * (target(extension) + e)};
  };
  const Sector left = sector(0, 1);
  const Sector right = num_residuals_ == 5 ? sector(3, 4) : Sector{};
  const double dental_radius = frame_ipd_ * (target(kDentalShow) + half(kDentalShow));
  if (left.r_hi <= 0.0 || (num_residuals_ == 5 && right.r_hi <= 0.0) || dental_radius < 0.0) {
    return false;  // the intervals decide these
  }
  // Y's generators: the variables, then the correctives with their products' intervals.
  const Eigen::Index k = form_.cols();
  const auto bounds = [&](Eigen::Index g) -> Interval {
    if (g < k) return {lower_(g), upper_(g)};
    const Corrective& c = correctives_[static_cast<std::size_t>(g - k)];
    const double p[4] = {lower_(c.a) * lower_(c.b), lower_(c.a) * upper_(c.b),
                         upper_(c.a) * lower_(c.b), upper_(c.a) * upper_(c.b)};
    return {*std::min_element(p, p + 4), *std::max_element(p, p + 4)};
  };
  const auto generator = [&](Eigen::Index g) {
    return g < k ? form_.col(g) : form_corrective_.col(g - k);
  };
  const Eigen::Index generators = k + static_cast<Eigen::Index>(correctives_.size());
  double magnitude = form0_(kMagnitude) + std::max({left.r_hi, right.r_hi, dental_radius});
  for (Eigen::Index g = 0; g < generators; ++g) {
    const Interval w = bounds(g);
    magnitude += generator(g)(kMagnitude) * std::max(-w.lo, w.hi);
  }
  // The linear oracle of P = Y − conv T: argmin over P of n·p.
  const auto oracle = [&](const Vector6& n) {
    Vector6 p = form0_.head<6>();
    for (Eigen::Index g = 0; g < generators; ++g) {
      const auto a = generator(g).template head<6>();
      const Interval w = bounds(g);
      p.noalias() += (n.dot(a) > 0.0 ? w.lo : w.hi) * a;
    }
    p.segment<2>(kVxLeft) -= SectorSupport(left, n.segment<2>(kVxLeft));
    const Eigen::Vector2d nd = n.segment<2>(kDx);
    if (!nd.isZero(0.0)) p.segment<2>(kDx) -= dental_radius / nd.norm() * nd;
    if (num_residuals_ == 5) p.segment<2>(kVxRight) -= SectorSupport(right, n.segment<2>(kVxRight));
    return p;
  };
  // Proven when min over P of n·p = n·oracle(n) is above the rounding margin: the check
  // does not rest on Wolfe's arithmetic, only on the n it found.
  const auto margin = [&](const Vector6& n) { return kWiden * (1.0 + magnitude) * n.lpNorm<1>(); };

  // Wolfe's minimum-norm point: x = Σ λ_i s_i over a corral of points s_i of P.
  Eigen::Matrix<double, 6, kCorral> corral;
  Eigen::Matrix<double, kCorral, 1> lambda = Eigen::Matrix<double, kCorral, 1>::Zero();
  int size = 1;
  Vector6 centre = form0_.head<6>();
  for (Eigen::Index g = 0; g < generators; ++g) {
    const Interval w = bounds(g);
    centre.noalias() += 0.5 * (w.lo + w.hi) * generator(g).template head<6>();
  }
  corral.col(0) = oracle(-centre);  // a start toward the box centre's image
  lambda(0) = 1.0;
  Vector6 x = corral.col(0);
  double previous = std::numeric_limits<double>::infinity();
  for (int step = 0; step < kMaxMajorSteps; ++step) {
    const double xx = x.squaredNorm();
    // Giving up (never a wrong answer): ‖x‖ bounds the distance from above and, in exact
    // arithmetic, only decreases, and x·q <= ‖x‖² (x is in P); so no later x passes the
    // check once ‖x‖ is within the margin, nor once it stalls.
    if (!(xx < previous) || !(std::sqrt(xx) > kWiden * (1.0 + magnitude))) return false;
    previous = xx;
    const Vector6 q = oracle(x);
    if (x.dot(q) > margin(x)) return true;
    if (xx - x.dot(q) <= 1e-12 * xx || size == kCorral) return false;  // x is the minimum
    corral.col(size) = q;
    lambda(size) = 0.0;
    ++size;
    for (int minor = 0; minor <= kCorral; ++minor) {
      // The affine minimiser α of ‖Σ α_i s_i‖ over the corral (Σ α_i = 1): the bordered
      // system [0 1ᵀ; 1 G] [μ; α] = [1; 0], of its own size (at most kCorral + 1, on the
      // stack). Padding it with an identity, as before, gave the same pivots (the padded
      // rows are zero in the used columns) at the cost of a 9 × 9 LU; the proof does not
      // rest on this arithmetic anyway (margin above).
      using Bordered =
          Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kCorral + 1, kCorral + 1>;
      using BorderedVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kCorral + 1, 1>;
      Bordered a(size + 1, size + 1);
      BorderedVector rhs = BorderedVector::Zero(size + 1);
      a(0, 0) = 0.0;
      rhs(0) = 1.0;
      for (int i = 0; i < size; ++i) {
        a(0, i + 1) = a(i + 1, 0) = 1.0;
        for (int j = 0; j < size; ++j) a(i + 1, j + 1) = corral.col(i).dot(corral.col(j));
      }
      const BorderedVector solution = Eigen::PartialPivLU<Bordered>(a).solve(rhs);
      if (!solution.allFinite()) return false;
      const auto alpha = solution.segment(1, size);
      // Move from λ toward α, as far as the weights stay >= 0 (all the way when α >= 0),
      // and drop the points whose weight reaches 0.
      double theta = 1.0;
      for (int i = 0; i < size; ++i) {
        if (alpha(i) < 0.0) theta = std::min(theta, lambda(i) / (lambda(i) - alpha(i)));
      }
      lambda.head(size) = (1.0 - theta) * lambda.head(size) + theta * alpha;
      const bool interior = theta == 1.0;
      for (int i = size - 1; i >= 0; --i) {
        if (lambda(i) > 1e-12) continue;
        --size;
        corral.col(i) = corral.col(size);
        lambda(i) = lambda(size);
      }
      if (size == 0) return false;
      lambda.head(size) /= lambda.head(size).sum();
      if (interior) break;
    }
    x = corral.leftCols(size) * lambda.head(size);
  }
  return false;
}

bool BlendshapeSolver::ProvablyUnreachable(const FeatureVector& target,
                                           const SideTargets& sides) const {
  const Vector5 t = FitTarget(target, sides);
  if (!frame_fixed_ || !t.allFinite()) return false;
  ResidualEnclosure e;
  if (!EncloseBox(t, lower_, upper_, &e)) return false;
  const double tol = options_.reachable_tolerance;
  for (int i = 0; i < num_residuals_; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    if (e.lower[ui] > tol || e.upper[ui] < -tol) return true;
  }
  return Separate(t);
}

}  // namespace smiled
