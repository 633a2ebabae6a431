// smiled/scaling.h — the per-feature affine map between facial space (raw units: degrees,
// IPD fractions) and the scaled space the PVL classifier works in (DESIGN §2).
//
//   minmax (default): x_s = (x - lower) / (upper - lower)   → the stimulus box is [0, 1]^d
//   zscore:           x_s = (x - mean) / sd                  (population sd over stimuli)
//   none:             x_s = x
//
// A Scaling is plain data: every field is a number the server persists (lower/upper per
// feature always, mean/sd per feature for zscore) and hands back to `FromParameters` after a
// restart; Forward/Inverse are computed from those numbers only, so a rebuilt Scaling maps
// bit-for-bit like the original. `lower`/`upper` (the stimulus bounding box, raw units) are
// also the default sampling domain for every method.
//
// A feature whose range is zero (all stimuli equal) gets divisor 1 under minmax (and sd 1
// under zscore) so the map stays finite; the domain then has zero width along it.
//
// Thread-safety: plain value; const methods are safe to call concurrently.
#ifndef SMILED_SCALING_H_
#define SMILED_SCALING_H_

#include <string_view>

#include <Eigen/Core>

#include "smiled/status.h"

namespace smiled {

enum class ScalingMethod { kMinMax, kZScore, kNone };

// "minmax", "zscore", "none".
std::string_view ScalingMethodName(ScalingMethod method);
// Inverse of ScalingMethodName; InvalidArgument (field "scaling.method") otherwise.
Result<ScalingMethod> ParseScalingMethod(std::string_view name);

struct Scaling {
  ScalingMethod method = ScalingMethod::kMinMax;
  Eigen::VectorXd lower;  // stimulus bounding box minimum per feature, raw units
  Eigen::VectorXd upper;  // stimulus bounding box maximum per feature, raw units
  Eigen::VectorXd mean;   // zscore only (empty otherwise): per-feature mean of the stimuli
  Eigen::VectorXd sd;     // zscore only (empty otherwise): per-feature population sd

  // Fits `method` to the stimulus set `points` (rows = stimuli, cols = features, raw units).
  // Errors: InvalidArgument if there are no rows/cols or a value is not finite.
  static Result<Scaling> Fit(ScalingMethod method, const Eigen::MatrixXd& points);

  // Rebuilds a Scaling from persisted numbers (mean/sd are ignored unless zscore).
  // Errors: InvalidArgument on size mismatch, non-finite values, lower > upper, sd < 0.
  static Result<Scaling> FromParameters(ScalingMethod method, Eigen::VectorXd lower,
                                        Eigen::VectorXd upper, Eigen::VectorXd mean = {},
                                        Eigen::VectorXd sd = {});

  // Checks the invariants FromParameters enforces.
  Status Validate() const;

  int dim() const { return static_cast<int>(lower.size()); }

  // Raw → scaled and back, for one point (size dim()) or for rows of a matrix.
  Eigen::VectorXd Forward(const Eigen::VectorXd& raw) const;
  Eigen::VectorXd Inverse(const Eigen::VectorXd& scaled) const;
  Eigen::MatrixXd ForwardRows(const Eigen::MatrixXd& raw) const;
  Eigen::MatrixXd InverseRows(const Eigen::MatrixXd& scaled) const;

  // Per-feature offset and divisor of the affine map: x_s = (x - offset) / divisor.
  double offset(int feature) const;
  double divisor(int feature) const;
};

}  // namespace smiled

#endif  // SMILED_SCALING_H_
