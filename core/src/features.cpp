// Facial-space features (DESIGN §2) and their analytic derivatives.
#include "smiled/features.h"

#include <cmath>
#include <numbers>
#include <string>

namespace smiled {
namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

bool AllFinite(const Eigen::Vector3d& v) { return v.allFinite(); }

}  // namespace

std::string_view FeatureErrorMessage(FeatureError error) {
  switch (error) {
    case FeatureError::kOk:
      return "ok";
    case FeatureError::kNonFinite:
      return "a control point or the up axis is not finite";
    case FeatureError::kZeroUp:
      return "the up axis is the zero vector";
    case FeatureError::kZeroIpd:
      return "the pupils coincide (IPD = 0): no lateral axis";
    case FeatureError::kUpAlongPupilLine:
      return "the up axis is parallel to the pupil line: no frontal up direction";
    case FeatureError::kCornerAtMouthCentre:
      return "the mouth corner is at the mouth centre in the frontal plane: the angle is "
             "undefined";
  }
  return "unknown feature error";
}

FeatureError ComputeFeatureFrame(const Eigen::Vector3d& pupil_left,
                                 const Eigen::Vector3d& pupil_right, const Eigen::Vector3d& up,
                                 FeatureFrame* frame) noexcept {
  const double up_norm = up.norm();
  if (!(up_norm > 0.0)) return FeatureError::kZeroUp;
  frame->u = up / up_norm;
  // Lateral axis x̂ = (P_l − P_r)/IPD (§2).
  const Eigen::Vector3d pupil_line = pupil_left - pupil_right;
  frame->ipd = pupil_line.norm();
  const double point_scale = pupil_left.norm() + pupil_right.norm();
  if (!(frame->ipd > 1e-12 * point_scale) || !(frame->ipd > 0.0)) return FeatureError::kZeroIpd;
  frame->x = pupil_line / frame->ipd;
  // Frontal up axis ŷ = normalize(up − (up·x̂) x̂) (§2).
  frame->a = frame->u.dot(frame->x);
  const Eigen::Vector3d y_raw = frame->u - frame->a * frame->x;
  frame->y_norm = y_raw.norm();
  if (!(frame->y_norm > 1e-6)) return FeatureError::kUpAlongPupilLine;
  frame->y = y_raw / frame->y_norm;
  return FeatureError::kOk;
}

namespace {

// The features of U, L and C measured in `frame`, and their Jacobian: the pupil columns
// (through the frame) only when `pupils`, else left 0.
FeatureError MouthFeatures(const FeaturePoints& p, const FeatureFrame& frame, bool pupils,
                           FeatureVector* features, FeatureJacobian* jacobian) noexcept {
  const Eigen::Vector3d &u = frame.u, &x = frame.x, &y = frame.y;
  const double ipd = frame.ipd, a = frame.a, y_norm = frame.y_norm;

  // Mouth centre M, corner offset v = C − M, lip gap d = U − L (§2).
  const Eigen::Vector3d v = p.mouth_corner - 0.5 * (p.upper_lip + p.lower_lip);
  const Eigen::Vector3d d = p.upper_lip - p.lower_lip;
  const double vx = v.dot(x);
  const double vy = v.dot(y);
  const double r = std::hypot(vx, vy);
  if (!(r > 1e-9 * ipd)) return FeatureError::kCornerAtMouthCentre;
  const double dx = d.dot(x);
  const double dy = d.dot(y);
  const double rd = std::hypot(dx, dy);

  (*features)(kLipCornerAngle) = std::atan2(vy, vx) * kRadToDeg;
  (*features)(kLipCornerExtension) = r / ipd;
  (*features)(kDentalShow) = rd / ipd;
  if (!features->allFinite()) return FeatureError::kNonFinite;
  if (jacobian == nullptr) return FeatureError::kOk;

  // Chain rule. With P = P_l − P_r:
  //   dx̂/dP = (I − x̂x̂ᵀ)/IPD,  dŷ/dP = (I − ŷŷᵀ)/|y_raw| · (−(x̂ uᵀ + a I)) · dx̂/dP,
  //   dIPD/dP = x̂ᵀ.
  // A feature s(q_x, q_y, IPD) of a vector q then has
  //   ds/dq = s_x x̂ᵀ + s_y ŷᵀ,  ds/dP = s_x qᵀ dx̂/dP + s_y qᵀ dŷ/dP + s_ipd x̂ᵀ.
  Eigen::Matrix3d dx_dp = Eigen::Matrix3d::Zero(), dy_dp = Eigen::Matrix3d::Zero();
  if (pupils) {
    const Eigen::Matrix3d identity = Eigen::Matrix3d::Identity();
    dx_dp = (identity - x * x.transpose()) / ipd;
    const Eigen::Matrix3d dy_dyraw = (identity - y * y.transpose()) / y_norm;
    const Eigen::Matrix3d dyraw_dx = -(x * u.transpose() + a * identity);
    dy_dp = dy_dyraw * dyraw_dx * dx_dp;
  }

  const auto row_q = [&](double sx, double sy) -> Eigen::RowVector3d {
    return sx * x.transpose() + sy * y.transpose();
  };
  const auto row_p = [&](const Eigen::Vector3d& q, double sx, double sy,
                         double s_ipd) -> Eigen::RowVector3d {
    return sx * q.transpose() * dx_dp + sy * q.transpose() * dy_dp + s_ipd * x.transpose();
  };

  jacobian->setZero();
  const double r2 = r * r;
  {  // Angle: θ = atan2(v_y, v_x) in degrees.
    const double sx = -vy / r2 * kRadToDeg;
    const double sy = vx / r2 * kRadToDeg;
    const Eigen::RowVector3d dv = row_q(sx, sy);
    jacobian->block<1, 3>(kLipCornerAngle, kJacMouthCorner) = dv;
    jacobian->block<1, 3>(kLipCornerAngle, kJacUpperLip) = -0.5 * dv;
    jacobian->block<1, 3>(kLipCornerAngle, kJacLowerLip) = -0.5 * dv;
    if (pupils) {
      const Eigen::RowVector3d dp = row_p(v, sx, sy, 0.0);
      jacobian->block<1, 3>(kLipCornerAngle, kJacPupilLeft) = dp;
      jacobian->block<1, 3>(kLipCornerAngle, kJacPupilRight) = -dp;
    }
  }
  {  // Extension: |v_⊥| / IPD.
    const double sx = vx / (r * ipd);
    const double sy = vy / (r * ipd);
    const Eigen::RowVector3d dv = row_q(sx, sy);
    jacobian->block<1, 3>(kLipCornerExtension, kJacMouthCorner) = dv;
    jacobian->block<1, 3>(kLipCornerExtension, kJacUpperLip) = -0.5 * dv;
    jacobian->block<1, 3>(kLipCornerExtension, kJacLowerLip) = -0.5 * dv;
    if (pupils) {
      const Eigen::RowVector3d dp = row_p(v, sx, sy, -r / (ipd * ipd));
      jacobian->block<1, 3>(kLipCornerExtension, kJacPupilLeft) = dp;
      jacobian->block<1, 3>(kLipCornerExtension, kJacPupilRight) = -dp;
    }
  }
  if (rd > 0.0) {  // Dental show: |d_⊥| / IPD (subgradient 0 at d_⊥ = 0).
    const double sx = dx / (rd * ipd);
    const double sy = dy / (rd * ipd);
    const Eigen::RowVector3d dd = row_q(sx, sy);
    jacobian->block<1, 3>(kDentalShow, kJacUpperLip) = dd;
    jacobian->block<1, 3>(kDentalShow, kJacLowerLip) = -dd;
    if (pupils) {
      const Eigen::RowVector3d dp = row_p(d, sx, sy, -rd / (ipd * ipd));
      jacobian->block<1, 3>(kDentalShow, kJacPupilLeft) = dp;
      jacobian->block<1, 3>(kDentalShow, kJacPupilRight) = -dp;
    }
  }
  return FeatureError::kOk;
}

}  // namespace

FeatureError EvaluateFeatures(const FeaturePoints& p, const Eigen::Vector3d& up,
                              FeatureVector* features, FeatureJacobian* jacobian) noexcept {
  if (!AllFinite(p.upper_lip) || !AllFinite(p.lower_lip) || !AllFinite(p.mouth_corner) ||
      !AllFinite(p.pupil_left) || !AllFinite(p.pupil_right) || !AllFinite(up)) {
    return FeatureError::kNonFinite;
  }
  FeatureFrame frame;
  if (const FeatureError e = ComputeFeatureFrame(p.pupil_left, p.pupil_right, up, &frame);
      e != FeatureError::kOk) {
    return e;
  }
  return MouthFeatures(p, frame, true, features, jacobian);
}

FeatureError EvaluateFeaturesInFrame(const FeaturePoints& p, const FeatureFrame& frame,
                                     FeatureVector* features, FeatureJacobian* jacobian) noexcept {
  if (!AllFinite(p.upper_lip) || !AllFinite(p.lower_lip) || !AllFinite(p.mouth_corner)) {
    return FeatureError::kNonFinite;
  }
  return MouthFeatures(p, frame, false, features, jacobian);
}

Result<FeatureVector> ComputeFeatures(const FeaturePoints& points, const Eigen::Vector3d& up) {
  FeatureVector f;
  const FeatureError error = EvaluateFeatures(points, up, &f, nullptr);
  if (error != FeatureError::kOk) {
    return Unexpected(Status::InvalidArgument(std::string(FeatureErrorMessage(error))));
  }
  return f;
}

FeatureError EvaluateSideFeatures(const FeaturePoints& points, MouthSide side,
                                  const Eigen::Vector3d& up, FeatureVector* features,
                                  FeatureJacobian* jacobian) noexcept {
  if (side == MouthSide::kLeft) return EvaluateFeatures(points, up, features, jacobian);
  // Mirror across the sagittal plane by swapping the pupils: x̂ → −x̂, ŷ and IPD unchanged.
  FeaturePoints mirrored = points;
  mirrored.pupil_left = points.pupil_right;
  mirrored.pupil_right = points.pupil_left;
  const FeatureError error = EvaluateFeatures(mirrored, up, features, jacobian);
  if (error != FeatureError::kOk || jacobian == nullptr) return error;
  // Back to the caller's labels: the mirrored "left pupil" column block is P_r.
  const Eigen::Matrix<double, kNumFeatures, 3> left =
      jacobian->block<kNumFeatures, 3>(0, kJacPupilLeft);
  jacobian->block<kNumFeatures, 3>(0, kJacPupilLeft) =
      jacobian->block<kNumFeatures, 3>(0, kJacPupilRight);
  jacobian->block<kNumFeatures, 3>(0, kJacPupilRight) = left;
  return FeatureError::kOk;
}

Result<FeatureVector> ComputeSideFeatures(const FeaturePoints& points, MouthSide side,
                                          const Eigen::Vector3d& up) {
  FeatureVector f;
  const FeatureError error = EvaluateSideFeatures(points, side, up, &f, nullptr);
  if (error != FeatureError::kOk) {
    return Unexpected(Status::InvalidArgument(std::string(FeatureErrorMessage(error))));
  }
  return f;
}

}  // namespace smiled
