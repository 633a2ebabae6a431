// smiled/rig.h — a blendshape rig reduced to the control points the features read.
//
// DESIGN §5: a rig is a neutral shape plus B blendshapes (deltas); only the control points
// matter:
//
//   X(w) = X0 + Σ_b w_b ΔX_b + Σ_c w_{a(c)} w_{b(c)} ΔX_c          (§5, eq. rig)
//
// where the last sum runs over optional corrective combination shapes of two blendshapes.
// A rig names its control points; the five the features need (kUpperLip … kPupilRight) must
// be present, `mouth_corner_right` is optional, any other named point (e.g. the outer lip
// contour) is carried along unchanged. Loaders live in smiled/rig_io.h.
//
// Thread-safety: plain data and free functions; a const Rig may be shared between threads.
#ifndef SMILED_RIG_H_
#define SMILED_RIG_H_

#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "smiled/features.h"
#include "smiled/status.h"

namespace smiled {

// Control point names (DESIGN §2). The first five are required.
inline constexpr std::string_view kUpperLip = "upper_lip";
inline constexpr std::string_view kLowerLip = "lower_lip";
inline constexpr std::string_view kMouthCornerLeft = "mouth_corner_left";
inline constexpr std::string_view kPupilLeft = "pupil_left";
inline constexpr std::string_view kPupilRight = "pupil_right";
inline constexpr std::string_view kMouthCornerRight = "mouth_corner_right";  // optional

// The five points in FeaturePoints order.
inline constexpr std::string_view kRequiredPoints[] = {kUpperLip, kLowerLip, kMouthCornerLeft,
                                                       kPupilLeft, kPupilRight};

struct Blendshape {
  std::string name;         // the rig's canonical name (ARKit "mouthSmileLeft")
  std::string source_name;  // the name in the source file ("mouthSmile_L"); may equal name
  Eigen::Matrix3Xd deltas;  // ΔX_b: one column per control point, in Rig::points order
};

// A corrective combination shape ΔX_c, weighted by w_a · w_b (§5).
struct CorrectiveShape {
  std::string name;         // unique among correctives (e.g. "jawOpen+mouthSmileLeft")
  int shape_a = -1;         // index into Rig::blendshapes
  int shape_b = -1;         // index into Rig::blendshapes, != shape_a
  Eigen::Matrix3Xd deltas;  // one column per control point
};

struct Rig {
  std::string name;                 // display name; may be empty
  std::string units;                // informational ("cm"); may be empty
  std::vector<std::string> points;  // control point names; column order of neutral/deltas
  Eigen::Matrix3Xd neutral;         // X0
  std::vector<Blendshape> blendshapes;
  std::vector<CorrectiveShape> correctives;
  std::optional<Eigen::Vector3d> up;  // the rig's up direction; unset = +Y (glTF)
};

// Limits every loader enforces (hostile inputs must not exhaust memory).
inline constexpr std::size_t kMaxRigPoints = 256;
inline constexpr std::size_t kMaxRigBlendshapes = 4096;
inline constexpr std::size_t kMaxRigCorrectives = 4096;
inline constexpr std::size_t kMaxNameLength = 256;

// The length of a name in characters (Unicode code points), as JSON Schema's maxLength
// counts it: the bytes of `s` that do not continue a UTF-8 sequence. Every name limit
// (kMaxNameLength, CompactRigOptions) is in these units, not in bytes.
inline std::size_t NameLength(std::string_view s) {
  std::size_t n = 0;
  for (const char c : s) n += (static_cast<unsigned char>(c) & 0xC0U) != 0x80U ? 1 : 0;
  return n;
}

// OK, or INVALID_ARGUMENT naming the first problem (field path such as
// "blendshapes[3].name"): matrix sizes, finite numbers, non-empty unique point / shape /
// corrective names, the five required points, corrective indices, a non-zero finite up,
// the limits above.
Status ValidateRig(const Rig& rig);

// The rig's up axis (unit length not guaranteed); +Y when the rig declares none.
Eigen::Vector3d RigUpAxis(const Rig& rig);

// Index of the blendshape / control point with that name, or -1.
int FindBlendshape(const Rig& rig, std::string_view name);
int FindControlPoint(const Rig& rig, std::string_view name);

// X(w) for a weight per blendshape (eq. rig). INVALID_ARGUMENT when the size differs.
Result<Eigen::Matrix3Xd> EvaluateRigPoints(const Rig& rig, const Eigen::VectorXd& weights);

// The features of X(w) in the rig's up frame (§2 ∘ §5).
Result<FeatureVector> RigFeatures(const Rig& rig, const Eigen::VectorXd& weights);

// Whether the rig carries the optional right corner (kMouthCornerRight).
bool HasRightCorner(const Rig& rig);

// The features of X(w) measured at the right corner, mirrored (EvaluateSideFeatures,
// MouthSide::kRight). NOT_FOUND (field "control_points.mouth_corner_right") when the rig has
// no right corner; otherwise the errors of RigFeatures().
Result<FeatureVector> RigRightFeatures(const Rig& rig, const Eigen::VectorXd& weights);

// A weight vector in Rig::blendshapes order from name → value pairs (missing names are 0).
// NOT_FOUND with field "weights.NAME" for a name the rig lacks; INVALID_ARGUMENT for a
// non-finite value.
Result<Eigen::VectorXd> WeightsFromNames(const Rig& rig,
                                         std::span<const std::pair<std::string, double>> named);

// The ARKit-style name of a source target name: a trailing "_L" / "_R" becomes "Left" /
// "Right" ("mouthSmile_L" → "mouthSmileLeft"); any other name is returned unchanged.
std::string CanonicalBlendshapeName(std::string_view source_name);

}  // namespace smiled

#endif  // SMILED_RIG_H_
