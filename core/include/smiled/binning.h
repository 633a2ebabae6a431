// smiled/binning.h — optimal 1-D partition of face means and the significance-driven choice
// of the number of bins (DESIGN §3, "rebinning").
//
// Building blocks:
//   OptimalPartitions  exact 1-D k-means (minimum within-group sum of squares over
//                      contiguous groups of the sorted values), Ckmeans.1d.dp style
//                      (Wang & Song 2011; divide-and-conquer row filling as in
//                      Ckmeans.1d.dp >= 4.0, Song & Zhong 2020): O(k_max * d log d) time,
//                      O(k_max * d) memory for d distinct values.
//   Rebin              for k = k_max down to 2: partition, one-way ANOVA over the face means
//                      grouped by bin, post-hoc tests of adjacent bins, and their
//                      selection-aware Monte Carlo versions (smiled/selection_test.h); the
//                      largest k whose ANOVA and adjacent pairs are all significant wins.
//                      Which p-values decide is RebinOptions::selection.decision: the
//                      selection-aware ones by default (issue 19: the classic ones, computed
//                      on bins cut from the same means, cannot say no), the classic ones for
//                      the report's exact behaviour. Both are reported.
//
// Pure functions; no I/O. Thread-safety: reentrant.
#ifndef SMILED_BINNING_H_
#define SMILED_BINNING_H_

#include <cstdint>
#include <limits>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "smiled/selection_test.h"
#include "smiled/stats.h"
#include "smiled/status.h"

namespace smiled {

// ---------------------------------------------------------------------------------------
// Optimal partition
// ---------------------------------------------------------------------------------------

// A partition of n sorted values into `k` contiguous clusters.
struct Partition {
  std::int64_t k = 0;            // clusters actually formed (see k_requested)
  std::int64_t k_requested = 0;  // the k asked for; > k when there are fewer distinct values
  // Cluster c holds the values at sorted positions [begin[c], begin[c+1]); begin.size() ==
  // k + 1, begin[0] == 0, begin[k] == n.
  std::vector<std::size_t> begin;
  std::vector<double> lower;      // smallest value of each cluster
  std::vector<double> upper;      // largest value of each cluster
  std::vector<double> mean;       // mean of each cluster
  std::vector<double> within_ss;  // sum of squared deviations from the cluster mean
  double total_within_ss = 0.0;   // sum of within_ss: the minimised objective
};

// The optimal partitions of `sorted_values` (ascending, finite, non-empty) into
// k = 1, 2, ..., k_max contiguous clusters, each minimising the total within-cluster sum
// of squares exactly (one dynamic programme serves every k). Element k-1 is the k-cluster
// partition.
//
// Ties: equal values are never split between clusters (there is always an optimal
// partition that keeps them together, and this one does), so boundaries fall only between
// distinct values and the answer is deterministic.
// k >= distinct values d: the vector stops at k = d (each distinct value its own cluster,
// total_within_ss = 0), so its size is min(k_max, d); OptimalPartition below reports the
// shortfall through k < k_requested.
// Errors (InvalidArgument): empty input, non-finite or unsorted values, k_max < 1.
// ResourceExhausted: min(k_max, d) * d > 2^27 (the DP tables would exceed ~2 GiB).
Result<std::vector<Partition>> OptimalPartitions(std::span<const double> sorted_values,
                                                 std::int64_t k_max);

// The optimal k-cluster partition; when there are only d < k distinct values it returns
// the d-cluster partition with k = d and k_requested = k. Errors as OptimalPartitions.
Result<Partition> OptimalPartition(std::span<const double> sorted_values, std::int64_t k);

// ---------------------------------------------------------------------------------------
// Rebin: choice of k
// ---------------------------------------------------------------------------------------

struct FaceMean {
  std::string id;
  double mean = 0.0;  // the face's mean quality score
  // The responses behind the mean and their sample sd (ddof 1), for the selection-aware
  // test's noise model (SelectionOptions::noise). n = 0: unknown; sd NaN: unknown (always
  // so for n = 1: one response has no sd, and the face's se comes from the pooled sd of the
  // other faces). A caller that gives no n for some face gets the classic decision, said
  // in RebinResult::selection_note.
  std::int64_t n = 0;
  double sd = std::numeric_limits<double>::quiet_NaN();
};

// Which p-values choose k.
enum class KDecision {
  kSelectionAware,  // the Monte Carlo p-values of smiled/selection_test.h (default)
  kClassic,         // ANOVA p < alpha and Tukey-Kramer p_adj < alpha: the report's rule
};
std::string_view KDecisionName(KDecision d);  // "selection-aware", "classic"

// How the selection-aware null gets each face's standard error se_i.
enum class NoiseModel {
  // se_i = s_pooled / sqrt(n_i), s_pooled^2 = sum (n_j - 1) sd_j^2 / sum (n_j - 1) over the
  // faces with n_j >= 2 (default). Under H0 the faces share one response distribution, so
  // its sd is estimated from every response (hundreds of degrees of freedom), where a face's
  // own sd from ~10 ratings is off by ~24 % and is 0 for a unanimous face; the statistics
  // divide by se^2, so such errors would make the test reject too often.
  kPooledSd,
  // se_i = sd_i / sqrt(n_i), the face's own; s_pooled / sqrt(n_i) when n_i < 2 or sd_i = 0.
  kOwnSd,
};
std::string_view NoiseModelName(NoiseModel m);  // "pooled-sd", "own-sd"

struct SelectionOptions {
  KDecision decision = KDecision::kSelectionAware;
  NoiseModel noise = NoiseModel::kPooledSd;
  // B and the seed of the simulation. The decision is "p <= alpha" (exact size alpha when
  // alpha (B + 1) is an integer). With (B + 1) * alpha < 1 no p can pass: every k is
  // rejected, and the rejection says to raise B. The adjacent tests stop sequentially
  // (stop_after, smiled/selection_test.h) at h = min(B, max(stop_after, ceil(alpha (B + 1))))
  // exceedances, which decides every k exactly as B draws would (h = 1 at the defaults: the
  // first simulated survey as separated as the data ends the test of a k that cannot pass);
  // a larger stop_after buys a more precise p for rejected k; 0 runs all B.
  SelectionTestOptions test{.stop_after = 1};
};

struct RebinOptions {
  // Largest number of bins tried. >= 2.
  std::int64_t k_max = 4;
  // Significance level for the ANOVA and every adjacent post-hoc pair. In (0, 1).
  double alpha = 0.001;
  // Classic (pooled variance) or Welch's ANOVA.
  AnovaMethod anova = AnovaMethod::kClassic;
  // Tukey-Kramer (pooled variance) or Games-Howell post-hoc tests.
  PosthocMethod posthoc = PosthocMethod::kTukeyKramer;
  // Bin labels by k, lowest bin first. Every k in [2, k_max] without an entry gets
  // "bin0", "bin1", ...; an entry must have exactly k distinct non-empty labels.
  std::map<std::int64_t, std::vector<std::string>> labels = {
      {2, {"None", "High"}},
      {3, {"None", "Medium", "High"}},
      {4, {"None", "Low", "Medium", "High"}},
  };
  // The selection-aware test (issue 19) and which p-values decide.
  SelectionOptions selection;

  Status Validate() const;
  // The labels used for k bins (configured or generated).
  std::vector<std::string> LabelsFor(std::int64_t k) const;
};

struct Bin {
  std::int64_t index = 0;  // 0 = lowest means
  std::string label;
  double lower = 0.0;                 // smallest face mean in the bin
  double upper = 0.0;                 // largest face mean in the bin
  double mean = 0.0;                  // mean of the face means
  std::vector<std::string> face_ids;  // ordered by (mean, id)
};

// Why a k was not chosen.
enum class RejectionCause {
  kTooFewDistinctMeans,              // fewer distinct face means than k
  kTestUndefined,                    // ANOVA / post-hoc not computable (e.g. zero within variance,
                                     // no within-bin degrees of freedom)
  kAnovaNotSignificant,              // ANOVA p >= alpha
  kAdjacentPairNotSignificant,       // some adjacent bins' p_adj >= alpha
  kSelectionAnovaNotSignificant,     // selection-aware ANOVA p > alpha
  kSelectionAdjacentNotSignificant,  // some adjacent pair's selection-aware p > alpha
};

struct KRejection {
  std::int64_t k = 0;
  RejectionCause cause = RejectionCause::kAnovaNotSignificant;
  // e.g. "k=4: Low vs Medium p_adj=0.02 >= alpha=0.001" (every failing pair is listed).
  std::string message;
  std::optional<double> anova_p;  // when the ANOVA was computed
  // The selection-aware p-values, when computed (ANOVA; adjacent pairs in order).
  std::optional<double> anova_p_selection;
  std::vector<double> adjacent_p_selection;
  std::int64_t adjacent_draws = 0;  // draws the adjacent test ran: B, or L when it stopped
};

// A post-hoc pair with the bins' labels.
struct BinPair {
  std::string a, b;  // labels, a below b
  PairwiseComparison comparison;
  // Adjacent pairs, under the selection-aware decision: the pair's Monte Carlo p-value
  // (smiled/selection_test.h, "adjacent"). nullopt for other pairs and the classic decision.
  std::optional<double> p_selection;
};

struct RebinResult {
  // The chosen number of bins, or 0 when no k >= 2 qualifies (then `reason` says why and
  // bins/anova/posthoc are empty: publish no model, answer 503 with the reason).
  std::int64_t k = 0;
  std::string reason;
  std::vector<Bin> bins;
  std::optional<AnovaTable> anova;      // of the chosen k
  std::optional<PosthocTable> posthoc;  // every pair of the chosen k
  std::vector<BinPair> pairs;           // posthoc->pairs with labels
  std::vector<KRejection> rejected;     // every k in (k, k_max], from k_max down
  // Which p-values decided k: options.selection.decision, or kClassic when the faces carry
  // no noise information (selection_note says why).
  KDecision decided_by = KDecision::kSelectionAware;
  std::string selection_note;
  // The selection-aware tests of the chosen k (selection-aware decision, k > 0).
  std::optional<SelectionTestResult> selection;
  std::int64_t draws = 0;       // B used (0: no selection-aware test ran)
  std::int64_t stop_after = 0;  // the adjacent tests' h (0: fixed B; see SelectionOptions)
  std::uint64_t seed = 0;       // seed used
};

// Chooses the bins for `faces` (the used faces: DESIGN §3) as described at the top of this
// file. The ANOVA and post-hoc tests run over the face means grouped by bin. Faces are
// ordered by (mean, id), so equal means are broken by id and the result is deterministic.
// No qualifying k is not an error (k = 0 with a reason; also for 0, 1 or 2 faces).
// Selection-aware decision: se_i as SelectionOptions::noise says; one set of one-mean null
// draws serves the ANOVA of every k, and the adjacent tests of k run only when k's ANOVA
// passed (a k rejected by its ANOVA reports no adjacent p_selection).
// Errors (InvalidArgument): invalid options, an empty or duplicate id, a non-finite mean,
// n < 0, sd negative or infinite.
Result<RebinResult> Rebin(std::span<const FaceMean> faces, const RebinOptions& options = {});

}  // namespace smiled

#endif  // SMILED_BINNING_H_
