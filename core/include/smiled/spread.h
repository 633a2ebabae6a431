// smiled/spread.h — spread sets (DESIGN §13): `count` points of a candidate pool chosen so
// that the smallest pairwise distance is large, for a crowd whose smiles must differ.
//
// Maximising the smallest pairwise distance exactly (max-min dispersion) is NP-hard; the
// greedy farthest-point traversal (Gonzalez 1985) is a 2-approximation of it: start from
// the first candidate, then repeatedly add the candidate farthest from the points chosen
// so far (the largest distance to its nearest chosen point; ties to the lowest index).
// With the candidates an exact-uniform draw of the region (≥ kSpreadPoolFactor × count of
// them, from the model's sampler), the set stays inside the region and depends only on the
// pool, so it is deterministic per seed. Cost: O(pool × count) distances, O(pool) memory.
//
// Thread-safety: free functions on values; safe from any thread.
#ifndef SMILED_SPREAD_H_
#define SMILED_SPREAD_H_

#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "smiled/status.h"

namespace smiled {

// Candidates per selected point that callers draw (DESIGN §13: at least 50 × count).
inline constexpr std::size_t kSpreadPoolFactor = 50;

struct SpreadSelection {
  std::vector<std::size_t> indices;  // rows of the pool, in selection order
  // The smallest Euclidean distance between two selected rows (+inf for one row).
  double min_distance = 0.0;
};

// Greedy farthest-point selection of `count` rows of `pool` (rows = points, any space:
// callers pass scaled space). Errors: InvalidArgument when count is 0 or exceeds the rows
// (field "count"), or a value is not finite (field "pool").
Result<SpreadSelection> SelectSpread(const Eigen::MatrixXd& pool, std::size_t count);

// The smallest Euclidean distance between two rows of `points` (+inf for fewer than two).
double MinPairwiseDistance(const Eigen::MatrixXd& points);

}  // namespace smiled

#endif  // SMILED_SPREAD_H_
