// smiled/selection_test.h — selection-aware Monte Carlo tests for the rebinning's choice of
// k (DESIGN §3, issue 19).
//
// Why. The bins are cut from the face means by the optimal partition and then tested on the
// same means, so the classic ANOVA and Tukey–Kramer p-values assume bins that were fixed in
// advance. They are not: the partition always finds separated groups, and a survey of pure
// noise got k = 4 at p = 2.7e-28. Here the selection is part of the test: the null is
// simulated, the same optimal partition is re-run on every simulated survey, and the
// observed statistic is ranked among the simulated ones,
//   p = (1 + #{T_sim >= T_obs}) / (1 + B)                 (Davison & Hinkley 1997, §4.2.1).
// p takes the values 1/(B+1), 2/(B+1), ..., 1; the test "p <= alpha" has size exactly alpha
// when alpha (B + 1) is an integer (B = 999, alpha = 0.001: the observed statistic must beat
// all 999 simulated ones).
//
// Noise. Each face mean carries its sampling standard error se_i (the caller decides how it
// is estimated: smiled/binning.h uses the pooled within-face sd / sqrt(n_i)). A simulated
// face mean is centre_i + se_i z_i, z_i iid N(0, 1) (a parametric bootstrap).
//
// The two statistics measure separation against that known noise, not against the spread
// of the means inside the bins. The classic F and q divide by the within-bin mean square of
// the face means, which contains the real differences between the faces of a bin; they are
// scale-free, so a survey whose faces differ continuously and by far more than their se
// (the demo survey: se 0.08, means 2.2..6.5) looks like Gaussian noise to them. Measured
// (NumPy prototype): with the scale-free F and pair t^2 the demo survey got no k at all (the
// best pair p was 0.002 at k = 2); with the statistics below it gets k = 4.
//   anova     F_se = [SS_between / (k - 1)] / mean_i(se_i^2), over the optimal k-partition.
//             The classic ANOVA F with the faces' known sampling variance in place of the
//             pooled within-bin mean square. Null: every face shares one mean (centre_i =
//             the mean of the face means; the statistic is shift-invariant).
//   adjacent  z_c^2 = (m_{c+1} - m_c)^2 / (V_c + V_{c+1}), V_g = sum_{i in g} se_i^2 / n_g^2,
//             for each adjacent pair c of the k-partition: the Tukey–Kramer statistic (q^2/2
//             up to the variance used) with the bins' known sampling variance. Statistic of a
//             sample: T = min_c z_c^2, the weakest adjacent separation (k qualifies only if
//             every adjacent pair does). Null: the data hold k - 1 levels, i.e. centre_i =
//             the mean of face i's bin in the optimal (k-1)-partition of the observed means
//             (for k = 2: one level, the ANOVA's null). Per pair, p_c = (1 + #{T_sim >=
//             z_c^2}) / (1 + B); the weakest pair's p_c is the test of k against k - 1.
// Why the (k-1)-level null and not the pair's own faces ("bins c and c+1 share a mean"):
// with two true clusters the 3-partition often cuts a middle bin out of the two clusters'
// tails; that bin's faces really do not share a mean with either neighbour, so the local
// null is rightly rejected and k = 3 wins (measured: 6-10 % of two-cluster surveys at a
// 4 se gap). Under a (k-1)-level null the simulated surveys make the same cut by chance, so
// k = 3 must beat what two levels produce. Nor the one-mean null for every k: that would
// compare a split of one cluster with splits of the whole survey, which is not the question
// "does k explain the data better than k - 1".
//
// Thread-safety: pure functions; reentrant.
#ifndef SMILED_SELECTION_TEST_H_
#define SMILED_SELECTION_TEST_H_

#include <cstdint>
#include <span>
#include <vector>

#include "smiled/status.h"

namespace smiled {

struct SelectionTestOptions {
  // Simulated surveys per test (B). In [1, 100000]; with alpha, (B + 1) * alpha >= 1 or the
  // test can never reject (checked by RebinOptions::Validate).
  std::int64_t draws = 999;
  // Seed of the simulation: MakeRng(seed, 1) draws the ANOVA's null, MakeRng(seed, 100 + k)
  // the adjacent test's null for k, so each test's draws do not depend on which others ran.
  std::uint64_t seed = 19;
  // Sequential stopping of the adjacent test (Besag & Clifford 1991, "Sequential Monte Carlo
  // p-values", Biometrika 78:301-304): the draws stop at the first L at which h = stop_after
  // simulated statistics are >= the weakest pair's observed z^2 (the largest p, the one that
  // decides). Its p is then h / L, a valid p-value of its own, and so is that of any pair
  // with h exceedances too (no draw fell between it and the weakest: its h-th exceedance is
  // the same draw); a test that reaches B draws first is the fixed-B test, p = (1 + exceed) /
  // (1 + B), draw for draw. The other pairs' counts are over the same L draws, p = (1 +
  // exceed) / (1 + L) (indicative: they do not decide). Why: a k that the data do not support (a
  // two-level survey tried at k = 4 and 3) ran all B draws for tests whose answer was clear after a
  // few, which was most of the cost of such a rebin (issue 19: 2,000 faces, two levels, 472 ms of
  // CPU against <= 200 ms). With h >= alpha (B + 1) a stopped test can never reject (h / L >= h / B
  // > alpha) and the fixed-B test would not have rejected either (it has >= h exceedances), while
  // an unstopped test is the fixed-B test: "p <= alpha" decides exactly as with all B draws
  // (smiled/binning.h raises h to that bound). The price is the precision of the p of a test
  // that does not reject: with h = 1 it is 1 / L. 0: never stop (every test runs B draws).
  // In [0, draws].
  std::int64_t stop_after = 0;

  Status Validate() const;
};

// A Monte Carlo p-value.
struct MonteCarloP {
  double observed = 0.0;    // the observed statistic
  std::int64_t exceed = 0;  // #{simulated >= observed}
  std::int64_t draws = 0;   // B, or L < B when a sequential test stopped (stop_after)
  double p = 1.0;           // (1 + exceed) / (1 + draws), or exceed / draws where it stopped
  bool stopped = false;     // the sequential test stopped at this statistic's h-th exceedance
};

// The statistics of one sample (observed or simulated) partitioned into k bins.
struct BinSeparation {
  double f_se = 0.0;             // F_se (top of this file)
  std::vector<double> adjacent;  // z_c^2, c = 0..k-2
  double min_adjacent = 0.0;     // min_c z_c^2
};

// Statistics of `sorted_means` (ascending) cut at `begin` (begin[0] = 0 < ... < begin[k] =
// n, k >= 2), with `se` the standard errors in the same order.
// Errors (InvalidArgument): sizes differ, bad begin, se not finite and > 0.
Result<BinSeparation> SeparationOf(std::span<const double> sorted_means, std::span<const double> se,
                                   std::span<const std::size_t> begin);

// The optimal k-partition of each sample (every sample a simulated mean per face, in the
// order of `se`), and its F_se (anova_null) and min_c z_c^2 (adjacent_null).
struct NullStatistics {
  std::vector<double> f_se;          // per sample
  std::vector<double> min_adjacent;  // per sample
};
// Errors (InvalidArgument): k < 2, a sample whose size is not se.size(), fewer than k
// values, a non-finite value; se as SeparationOf.
Result<NullStatistics> NullStatisticsOf(std::span<const std::vector<double>> samples,
                                        std::span<const double> se, std::int64_t k);

// The result of the selection-aware tests of one k.
struct SelectionTestResult {
  std::int64_t k = 0;
  MonteCarloP anova;                  // F_se against the one-mean null
  std::vector<MonteCarloP> adjacent;  // z_c^2 against the (k-1)-level null, per pair c
  // The simulated statistics (for oracles and plots): F_se under the one-mean null and
  // min_c z_c^2 under the (k-1)-level null, one per draw.
  std::vector<double> anova_null;
  std::vector<double> adjacent_null;
};

// The observed side of a test: sorted face means, their se, the observed k-partition.
struct ObservedBins {
  std::span<const double> sorted_means;  // ascending
  std::span<const double> se;            // same order, finite, > 0
  std::span<const std::size_t> begin;    // the partition being tested, k + 1 entries
};

// The null centres: the mean of face i's bin in the optimal `levels`-partition of
// `sorted_means` (levels = 1: the mean of all). Used for the adjacent test of k = levels + 1.
// Errors: as OptimalPartitions (smiled/binning.h).
Result<std::vector<double>> NullCentres(std::span<const double> sorted_means, std::int64_t levels);

// The tests with pre-drawn null samples (the golden oracle's entry point): `anova_samples`
// drawn under the one-mean null, `adjacent_samples` under the (k-1)-level null, each sample
// a simulated mean per face in the order of observed.sorted_means.
// Errors: as SeparationOf and NullStatisticsOf; an empty sample set.
Result<SelectionTestResult> SelectionTestWithSamples(
    const ObservedBins& observed, std::span<const std::vector<double>> anova_samples,
    std::span<const std::vector<double>> adjacent_samples);

// The seeded tests: draws B samples of each null (centre_i + se_i z_i, z from the seeded
// pcg64 stream of SelectionTestOptions; the adjacent null's first L when stop_after stops it)
// and evaluates them without storing the samples.
// Deterministic: same inputs and options => the same result, on every platform.
// Errors: as SelectionTestWithSamples; invalid options.
Result<SelectionTestResult> SelectionTest(const ObservedBins& observed,
                                          const SelectionTestOptions& options = {});

// Only the adjacent side of SelectionTest (the same draws): p per adjacent pair and the
// simulated min_c z_c^2, one per draw run (B, or the L of a stopped sequential test: the
// first L of the fixed-B test's draws, value for value).
struct AdjacentSelection {
  std::vector<MonteCarloP> pairs;
  std::vector<double> null;
};
Result<AdjacentSelection> AdjacentSelectionTests(const ObservedBins& observed,
                                                 const SelectionTestOptions& options = {});

// Only the ANOVA side of SelectionTest for every k in [2, k_max] from one set of draws (one
// optimal partition per draw serves every k): element k-2 is F_se's p-value for the k
// partition whose observed F_se is observed_f_se[k-2]. Same draws as SelectionTest's anova,
// and the same counts: a draw whose F_se is provably below every observed value (a
// floating-point-safe bound from its sum of squares) is not sorted or partitioned, which
// makes a strongly separated survey's test cost little more than its draws.
// Errors: k_max < 2, observed_f_se.size() != k_max - 1; se as SeparationOf.
Result<std::vector<MonteCarloP>> AnovaSelectionTests(std::span<const double> se,
                                                     std::span<const double> observed_f_se,
                                                     std::int64_t k_max,
                                                     const SelectionTestOptions& options = {});

}  // namespace smiled

#endif  // SMILED_SELECTION_TEST_H_
