// smiled/features.h — the three facial-space features of a face and their derivatives.
//
// DESIGN §2: from five control points of a face (upper and lower inner-lip midpoints U, L,
// the left mouth corner C, the pupils P_l, P_r) and the rig's up direction, measured in the
// frontal plane:
//
//   x̂ = (P_l − P_r)/IPD,  ŷ = normalize(up − (up·x̂) x̂),  M = (U + L)/2,  v = C − M,  d = U − L
//   lip_corner_angle     = atan2(v·ŷ, v·x̂)            (degrees)          (§2, eq. angle)
//   lip_corner_extension = hypot(v·x̂, v·ŷ) / IPD                         (§2, eq. extension)
//   dental_show          = hypot(d·x̂, d·ŷ) / IPD                         (§2, eq. dental show)
//
// The right corner C_r (optional on a rig) is measured mirrored across the sagittal plane
// (issue 20): the same formulas with the lateral axis flipped, x̂_r = (P_r − P_l)/IPD = −x̂
// (ŷ and IPD are unchanged by the flip), so a mirror-symmetric face reads the same angle
// and extension on both sides. Dental show does not depend on the corner.
//
// Thread-safety: free functions on values; safe from any thread.
#ifndef SMILED_FEATURES_H_
#define SMILED_FEATURES_H_

#include <array>
#include <string_view>

#include <Eigen/Core>

#include "smiled/status.h"

namespace smiled {

// Index of each feature in a FeatureVector.
inline constexpr int kLipCornerAngle = 0;
inline constexpr int kLipCornerExtension = 1;
inline constexpr int kDentalShow = 2;
inline constexpr int kNumFeatures = 3;

// The JSON/API names of the features, in FeatureVector order.
inline constexpr std::array<std::string_view, kNumFeatures> kFeatureNames = {
    "lip_corner_angle", "lip_corner_extension", "dental_show"};

// (lip_corner_angle [deg], lip_corner_extension, dental_show).
using FeatureVector = Eigen::Vector3d;

// The five control points the features read (rig units, any frame whose `up` is given).
struct FeaturePoints {
  Eigen::Vector3d upper_lip = Eigen::Vector3d::Zero();     // U: inner-lip upper midpoint
  Eigen::Vector3d lower_lip = Eigen::Vector3d::Zero();     // L: inner-lip lower midpoint
  Eigen::Vector3d mouth_corner = Eigen::Vector3d::Zero();  // C: the character's left corner
  Eigen::Vector3d pupil_left = Eigen::Vector3d::Zero();    // P_l (character's left eye)
  Eigen::Vector3d pupil_right = Eigen::Vector3d::Zero();   // P_r
};

// Column blocks of the 3×15 feature Jacobian: d f / d [U, L, C, P_l, P_r] (3 columns each).
inline constexpr int kJacUpperLip = 0;
inline constexpr int kJacLowerLip = 3;
inline constexpr int kJacMouthCorner = 6;
inline constexpr int kJacPupilLeft = 9;
inline constexpr int kJacPupilRight = 12;
inline constexpr int kNumPointCoordinates = 15;
using FeatureJacobian = Eigen::Matrix<double, kNumFeatures, kNumPointCoordinates>;

// Why a feature evaluation has no value. Degenerate geometry makes the frame or the angle
// undefined; the thresholds are relative so they do not depend on the rig's units.
enum class FeatureError {
  kOk = 0,
  kNonFinite,           // a point or the up axis has a NaN/Inf coordinate
  kZeroUp,              // |up| == 0
  kZeroIpd,             // IPD <= 1e-12 · (scale of the points)
  kUpAlongPupilLine,    // |up − (up·x̂)x̂| <= 1e-6 |up|: no frontal "up" direction
  kCornerAtMouthCentre  // |v projected| <= 1e-9 · IPD: the angle is undefined
};

std::string_view FeatureErrorMessage(FeatureError error);

// The facial frame of §2 from the pupils and `up` (finite; `up` need not be normalised):
// û = up/|up|, the lateral axis x̂ = (P_l − P_r)/IPD and the frontal up axis
// ŷ = y_raw/|y_raw|, y_raw = û − a x̂, a = û·x̂. EvaluateFeatures uses it, and so does the
// solver's reach proof, which needs the very frame the features are measured in.
// Errors: kZeroUp, kZeroIpd, kUpAlongPupilLine (then *frame is unspecified).
struct FeatureFrame {
  Eigen::Vector3d u, x, y;
  double ipd = 0.0;
  double a = 0.0;
  double y_norm = 0.0;  // |y_raw|
};
FeatureError ComputeFeatureFrame(const Eigen::Vector3d& pupil_left,
                                 const Eigen::Vector3d& pupil_right, const Eigen::Vector3d& up,
                                 FeatureFrame* frame) noexcept;

// The allocation-free core used by the solver: writes the features into `*features` and,
// when `jacobian` is not null, d features / d [U, L, C, P_l, P_r] into `*jacobian`.
// `up` need not be normalised. Dental show is hypot(), whose derivative at d = 0 is taken
// as 0 (a subgradient). Returns kOk or the reason; on error the outputs are unspecified.
FeatureError EvaluateFeatures(const FeaturePoints& points, const Eigen::Vector3d& up,
                              FeatureVector* features, FeatureJacobian* jacobian) noexcept;

// EvaluateFeatures with the pupils held where `frame` was computed (ComputeFeatureFrame of
// those pupils and `up`): for a caller whose pupils do not move (the solver when no shape
// moves them). Reads U, L and C of `points` only; the same features and U, L, C columns as
// EvaluateFeatures (the same operations), the pupil columns 0 (not computed).
FeatureError EvaluateFeaturesInFrame(const FeaturePoints& points, const FeatureFrame& frame,
                                     FeatureVector* features, FeatureJacobian* jacobian) noexcept;

// The same as a Result: INVALID_ARGUMENT with the reason for degenerate geometry.
Result<FeatureVector> ComputeFeatures(const FeaturePoints& points,
                                      const Eigen::Vector3d& up = Eigen::Vector3d::UnitY());

// The corner a per-side evaluation reads.
enum class MouthSide { kLeft, kRight };

// Per-side evaluation. kLeft is EvaluateFeatures(). kRight reads `points.mouth_corner` as the
// RIGHT corner C_r and measures it mirrored: angle = atan2(v·ŷ, −v·x̂), extension =
// hypot(v·x̂, v·ŷ)/IPD with v = C_r − M. The Jacobian keeps the column layout of
// FeatureJacobian in the caller's labels (kJacMouthCorner = C_r, kJacPupilLeft = P_l,
// kJacPupilRight = P_r). Same errors and no allocation, as EvaluateFeatures().
FeatureError EvaluateSideFeatures(const FeaturePoints& points, MouthSide side,
                                  const Eigen::Vector3d& up, FeatureVector* features,
                                  FeatureJacobian* jacobian) noexcept;

// The same as a Result (INVALID_ARGUMENT with the reason for degenerate geometry).
Result<FeatureVector> ComputeSideFeatures(const FeaturePoints& points, MouthSide side,
                                          const Eigen::Vector3d& up = Eigen::Vector3d::UnitY());

}  // namespace smiled

#endif  // SMILED_FEATURES_H_
