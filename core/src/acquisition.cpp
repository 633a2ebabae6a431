// The acquisition rules of the adaptive survey (smiled/acquisition.h, DESIGN §12).
#include "smiled/acquisition.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "smiled/random.h"

namespace smiled {

std::string_view AcquisitionRuleName(AcquisitionRule rule) {
  return rule == AcquisitionRule::kStraddle ? "straddle" : "misclassification";
}

Result<AcquisitionRule> ParseAcquisitionRule(std::string_view name) {
  if (name == "misclassification") return AcquisitionRule::kMisclassification;
  if (name == "straddle") return AcquisitionRule::kStraddle;
  return Unexpected(Status::InvalidArgument(
      "unknown acquisition rule '" + std::string(name) + "': misclassification or straddle",
      "rule"));
}

double AcquisitionValue(const PerceptionPrediction& p, const std::vector<double>& boundaries,
                        AcquisitionRule rule) {
  if (rule == AcquisitionRule::kStraddle) {
    double nearest = std::numeric_limits<double>::infinity();
    for (double b : boundaries) nearest = std::min(nearest, std::abs(p.mean - b));
    return boundaries.empty() ? 1.96 * p.sd : 1.96 * p.sd - nearest;
  }
  double best = 0.0;
  const int levels = static_cast<int>(boundaries.size()) + 1;
  for (int k = 0; k < levels; ++k) best = std::max(best, LevelConfidence(p, boundaries, k));
  return std::clamp(1.0 - best, 0.0, 1.0);
}

Eigen::MatrixXd UnitBoxCandidates(int count, int dim, std::uint64_t seed) {
  Eigen::MatrixXd points(std::max(count, 0), std::max(dim, 0));
  Rng rng = MakeRng(seed, /*stream=*/12);
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    for (Eigen::Index k = 0; k < points.cols(); ++k) points(i, k) = Uniform01(rng);
  }
  return points;
}

double NearestDistance(const Eigen::MatrixXd& points, Eigen::Index i,
                       const Eigen::MatrixXd& others) {
  double best = std::numeric_limits<double>::infinity();
  for (Eigen::Index j = 0; j < others.rows(); ++j) {
    best = std::min(best, (points.row(i) - others.row(j)).squaredNorm());
  }
  return std::sqrt(best);
}

std::optional<Eigen::Index> BestSeparated(const Eigen::MatrixXd& candidates,
                                          const std::vector<double>& values,
                                          const Eigen::MatrixXd& taken, double min_distance) {
  std::optional<Eigen::Index> best;
  for (Eigen::Index i = 0; i < candidates.rows(); ++i) {
    const double v = values[static_cast<std::size_t>(i)];
    if (!std::isfinite(v) || (best && v <= values[static_cast<std::size_t>(*best)])) continue;
    if (NearestDistance(candidates, i, taken) < min_distance) continue;
    best = i;
  }
  return best;
}

bool IsSweepPick(std::int64_t index, double share, double offset) {
  if (share <= 0.0) return false;
  if (share >= 1.0) return true;
  const double j = static_cast<double>(index);
  return std::floor((j + 1.0) * share + offset) > std::floor(j * share + offset);
}

}  // namespace smiled
