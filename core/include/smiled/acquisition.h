// smiled/acquisition.h — where the next survey rating teaches the perception model most
// (DESIGN §12, beyond the report). No I/O: plain numbers in, plain numbers out.
//
// Points live in the *box space*: each feature mapped to [0, 1] by the stimulus box
// (x_b = (x − lower) / (upper − lower)), so distances mean the same under every scaling.
//
// The value of asking about a point x (one more rating there). Two rules:
//
//   misclassification (default):  a(x) = 1 − max_k confidence(x, k)
//     the probability that a smile at x is not in the level the model thinks most likely.
//     Why: a served region (DESIGN §11) is {confidence(x, level) ≥ c}; its precision is lost
//     exactly where the model is sure of no level, and its variety is lost where it is
//     needlessly unsure. Both sit where a(x) is large: between levels (μ near a boundary)
//     and where there is no data (σ large). Far from every boundary a(x) → 0 even when σ is
//     large, so ratings are not spent on faces whose level nobody doubts (the sweep's
//     corners). a(x) integrated over the box is the expected misclassified volume; asking
//     at its maximiser is the greedy step that reduces it most where the GP's variance
//     reduction is local (a rating at x shrinks σ mostly within a length scale of x).
//   straddle (Bryan et al., NIPS 2005, level-set estimation):
//                                 a(x) = 1.96 σ(x) − min_k |μ(x) − b_k|
//     large where a boundary lies inside the 95 % band of f(x). Kept to compare.
//
// An existing face with n ratings already: the value of one more rating is a(x) / (n + 1).
// The variance of a face mean with noise s² is s²/n; a rating removes s²/(n(n+1)) of it, a
// share 1/(n+1) of what remains. So a face rated by nobody is worth a(x), and the stimuli
// the service created are rated up to `min_responses` (and on) before the next new one,
// unless a much more valuable spot opens.
//
// Thread-safety: pure functions.
#ifndef SMILED_ACQUISITION_H_
#define SMILED_ACQUISITION_H_

#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "smiled/perception.h"
#include "smiled/status.h"

namespace smiled {

enum class AcquisitionRule { kMisclassification, kStraddle };
std::string_view AcquisitionRuleName(AcquisitionRule rule);  // "misclassification", "straddle"
// Errors: InvalidArgument (field "rule") naming the accepted values.
Result<AcquisitionRule> ParseAcquisitionRule(std::string_view name);

// a(x) of the rule at a posterior (see the top of this file). `boundaries` from
// LevelBoundaries (may be empty: one level, nothing to learn: a(x) = 0, straddle 1.96 σ).
double AcquisitionValue(const PerceptionPrediction& p, const std::vector<double>& boundaries,
                        AcquisitionRule rule);

// The value of one more rating of a face whose a(x) is `value` and that has `n` ratings.
inline double RatingValue(double value, std::int64_t n) {
  return value / static_cast<double>((n < 0 ? 0 : n) + 1);
}

// `count` points uniform in the unit box [0, 1]^dim, deterministic per seed (rows).
Eigen::MatrixXd UnitBoxCandidates(int count, int dim, std::uint64_t seed);

// The Euclidean distance from row `i` of `points` to the nearest row of `others` (+inf when
// `others` has no rows). Both in box space, same number of columns.
double NearestDistance(const Eigen::MatrixXd& points, Eigen::Index i,
                       const Eigen::MatrixXd& others);

// The index of the candidate of largest `values[i]` whose distance to every row of `taken`
// is at least `min_distance` (box space); ties: the smaller index. nullopt when none
// qualifies. values.size() must equal candidates.rows().
std::optional<Eigen::Index> BestSeparated(const Eigen::MatrixXd& candidates,
                                          const std::vector<double>& values,
                                          const Eigen::MatrixXd& taken, double min_distance);

// Whether pick number `index` (0-based, per participant) stays on the sweep when a share
// `share` in [0, 1] of picks must: pick j is a sweep pick iff ⌊(j + 1)·share + o⌋ > ⌊j·share + o⌋
// with o in [0, 1) a per-participant offset. Every window of L consecutive picks then has
// ⌊L·share⌋ or ⌈L·share⌉ sweep picks (exactly the share, never a long run without one).
bool IsSweepPick(std::int64_t index, double share, double offset);

}  // namespace smiled

#endif  // SMILED_ACQUISITION_H_
