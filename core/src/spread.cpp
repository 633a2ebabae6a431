// Greedy farthest-point selection (smiled/spread.h).
#include "smiled/spread.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace smiled {

Result<SpreadSelection> SelectSpread(const Eigen::MatrixXd& pool, std::size_t count) {
  const auto rows = static_cast<std::size_t>(pool.rows());
  if (count == 0 || count > rows) {
    return tl::unexpected(
        Status::InvalidArgument("must be in [1, the number of candidates]", "count"));
  }
  if (!pool.allFinite()) {
    return tl::unexpected(Status::InvalidArgument("candidates must be finite", "pool"));
  }
  SpreadSelection out;
  out.indices.reserve(count);
  // nearest[i]: squared distance of candidate i to its nearest chosen point.
  std::vector<double> nearest(rows, std::numeric_limits<double>::infinity());
  std::vector<bool> taken(rows, false);
  std::size_t next = 0;
  while (true) {
    out.indices.push_back(next);
    taken[next] = true;
    if (out.indices.size() == count) break;
    const auto chosen = pool.row(static_cast<Eigen::Index>(next));
    double best = -1.0;
    for (std::size_t i = 0; i < rows; ++i) {
      const double d = (pool.row(static_cast<Eigen::Index>(i)) - chosen).squaredNorm();
      if (d < nearest[i]) nearest[i] = d;
      if (!taken[i] && nearest[i] > best) {
        best = nearest[i];
        next = i;
      }
    }
  }
  Eigen::MatrixXd chosen(static_cast<Eigen::Index>(count), pool.cols());
  for (std::size_t k = 0; k < count; ++k) {
    chosen.row(static_cast<Eigen::Index>(k)) = pool.row(static_cast<Eigen::Index>(out.indices[k]));
  }
  out.min_distance = MinPairwiseDistance(chosen);
  return out;
}

double MinPairwiseDistance(const Eigen::MatrixXd& points) {
  double best = std::numeric_limits<double>::infinity();
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    for (Eigen::Index j = i + 1; j < points.rows(); ++j) {
      best = std::min(best, (points.row(i) - points.row(j)).squaredNorm());
    }
  }
  return std::sqrt(best);
}

}  // namespace smiled
