// smiled/stats.h — survey statistics: per-face aggregates, outlier suppression, one-way
// ANOVA and pairwise post-hoc tests (DESIGN §3).
//
// Everything here is a pure function of its arguments (plain structs in, result structs
// out, no I/O, no global state). The numbers are meant to match SciPy 1.10
// (`scipy.stats.f_oneway`, `scipy.stats.tukey_hsd`, numpy's default percentile) to 1e-9
// relative for statistics; tests/core/stats_test.cpp checks that against fixtures written by
// tests/golden/make_stats_golden.py.
//
// Thread-safety: all functions are reentrant; values may be copied between threads.
#ifndef SMILED_STATS_H_
#define SMILED_STATS_H_

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "smiled/status.h"

namespace smiled {

// ---------------------------------------------------------------------------------------
// Aggregates
// ---------------------------------------------------------------------------------------

// Running count, mean and sum of squared deviations (M2) of one face's quality scores.
//
// Updated one score at a time with Welford's (1962) recurrence and merged with Chan, Golub
// & LeVeque's (1979) pairwise formula, so ingest can keep an aggregate per face and update
// it incrementally (or combine partial aggregates) without re-reading the responses, and
// without the cancellation of the textbook sum/sum-of-squares formula.
// Merging is exact up to rounding: Merge(a, b) equals adding b's scores to a one by one.
// The recurrences run on x - shift (shift = the first score, or the stored mean), so data
// on a large offset (1e6 + noise of 1e-3) keep their digits.
class Aggregate {
 public:
  Aggregate() = default;  // n = 0

  // Rebuilds an aggregate from stored moments (e.g. a face_aggregates row).
  // Errors (InvalidArgument): n < 0; non-finite mean or m2; m2 < 0; n == 0 with a non-zero
  // mean or m2; n == 1 with m2 != 0.
  static Result<Aggregate> FromMoments(std::int64_t n, double mean, double m2);

  // Adds one observation. Errors (InvalidArgument, aggregate unchanged): x not finite.
  Status Add(double x);

  // Adds every observation of `other` (Chan et al. 1979, eq. 2.1b):
  //   n = na + nb, d = mean_b - mean_a, mean = mean_a + d*nb/n, M2 = M2a + M2b + d^2*na*nb/n.
  void Merge(const Aggregate& other);

  std::int64_t n() const { return n_; }
  double mean() const { return shift_ + offset_; }  // 0 when n == 0
  double m2() const { return m2_; }                 // sum of squared deviations from the mean

  // Sample variance M2/(n-1) (ddof = 1, numpy `var(ddof=1)`); nullopt when n < 2.
  std::optional<double> Variance() const;
  // Sample standard deviation sqrt(Variance()); nullopt when n < 2.
  std::optional<double> Sd() const;
  // Standard error of the mean sd/sqrt(n); nullopt when n < 2.
  std::optional<double> Se() const;

 private:
  std::int64_t n_ = 0;
  double shift_ = 0.0;   // first observation (or the stored mean)
  double offset_ = 0.0;  // mean - shift
  double m2_ = 0.0;
};

// Percentile of `sorted` (ascending, non-empty, finite) by numpy's default "linear" method
// (Hyndman & Fan type 7): h = (n-1)*p/100, x[floor h] + (h - floor h)*(x[floor h + 1] -
// x[floor h]). `p` in [0, 100]. Errors (InvalidArgument): empty input, p outside [0, 100]
// or NaN, input not sorted or not finite.
Result<double> PercentileLinear(std::span<const double> sorted, double p);

// ---------------------------------------------------------------------------------------
// Suppression: pending and excluded faces
// ---------------------------------------------------------------------------------------

enum class FaceStatus { kUsed, kPending, kExcluded };
// "used", "pending", "excluded" (the API's `status` field).
std::string_view FaceStatusName(FaceStatus status);

enum class SuppressionReason {
  kNone,             // used
  kTooFewResponses,  // pending: n < min_responses
  kSeOutlier,        // excluded: se > Q3 + fence_multiplier * IQR
};
// "", "too_few_responses", "se_outlier" (the API's `reason` field).
std::string_view SuppressionReasonName(SuppressionReason reason);

struct SuppressionOptions {
  // A face is pending while it has fewer responses than this. Must be >= 2, so every
  // non-pending face has an se.
  std::int64_t min_responses = 5;
  // Whether to exclude faces whose se is an upper outlier among the non-pending faces.
  bool exclude_se_outliers = true;
  // The fence is Q3 + fence_multiplier * (Q3 - Q1) of the non-pending faces' se (Tukey's
  // 1.5 IQR rule by default). Must be finite and >= 0.
  double fence_multiplier = 1.5;

  Status Validate() const;
};

struct FaceAggregate {
  std::string id;
  Aggregate aggregate;
};

struct FaceVerdict {
  std::string id;
  FaceStatus status = FaceStatus::kUsed;
  SuppressionReason reason = SuppressionReason::kNone;
  std::int64_t n = 0;
  double mean = 0.0;
  std::optional<double> sd;  // nullopt when n < 2
  std::optional<double> se;  // nullopt when n < 2
  // Human-readable explanation, e.g. "n=3 < min_responses=5" or "se=0.41 > fence=0.32";
  // empty for used faces.
  std::string message;
};

struct SuppressionResult {
  std::vector<FaceVerdict> faces;  // same order as the input
  // Quartiles and fence of the non-pending faces' se; present when at least one face is
  // non-pending and exclude_se_outliers is on.
  std::optional<double> q1, q3, fence;
  std::int64_t used = 0, pending = 0, excluded = 0;
};

// Classifies every face as pending (n < min_responses), excluded (se > fence) or used.
// The fence is computed over all non-pending faces, including those it then excludes (one
// pass, as DESIGN §3 says; no iteration). A face's se equal to the fence is used.
// Errors (InvalidArgument): invalid options; an empty or duplicate id.
Result<SuppressionResult> Suppress(std::span<const FaceAggregate> faces,
                                   const SuppressionOptions& options = {});

// ---------------------------------------------------------------------------------------
// One-way ANOVA
// ---------------------------------------------------------------------------------------

enum class AnovaMethod {
  kClassic,  // Fisher's F with pooled within-group variance (scipy.stats.f_oneway)
  kWelch,    // Welch's (1951) heteroscedastic F (R oneway.test(var.equal = FALSE))
};
std::string_view AnovaMethodName(AnovaMethod method);  // "classic", "welch"

struct AnovaOptions {
  AnovaMethod method = AnovaMethod::kClassic;
  Status Validate() const;
};

// A one-way ANOVA table. ss_* and ms_* are always the classic (pooled) sums of squares, so
// the table reads the same for both methods; `f`, `df_within` and `p` are the method's.
struct AnovaTable {
  AnovaMethod method = AnovaMethod::kClassic;
  std::int64_t groups = 0;   // k
  std::int64_t n_total = 0;  // N
  double ss_between = 0.0;   // sum_g n_g (mean_g - grand mean)^2
  double ss_within = 0.0;    // sum_g sum_i (x_gi - mean_g)^2
  double ss_total = 0.0;     // ss_between + ss_within
  double df_between = 0.0;   // k - 1
  double df_within = 0.0;    // classic: N - k; Welch: (k^2-1) / (3 sum (1-w_g/W)^2/(n_g-1))
  double ms_between = 0.0;   // ss_between / (k - 1)
  double ms_within = 0.0;    // ss_within / (N - k) (the pooled MSE)
  double f = 0.0;            // classic: ms_between / ms_within; Welch: Welch's F*
  double p = 1.0;            // upper tail of F(df_between, df_within) at f (Boost.Math)
};

// One-way ANOVA over `groups` (each a vector of observations).
// Classic: F = MS_between / MS_within, p = Q_F(F; k-1, N-k), computed as the complement of
// Boost.Math's fisher_f CDF, so small p are exact rather than 1 - cdf.
// Welch (1951): w_g = n_g/s_g^2, F* = [sum w_g (m_g - m_w)^2 / (k-1)] /
//   [1 + 2(k-2)/(k^2-1) * sum (1 - w_g/W)^2/(n_g-1)], df = (k-1, (k^2-1)/(3 sum ...)).
// Errors:
//   InvalidArgument: fewer than 2 groups (field "groups"), an empty group ("groups[i]"),
//     a NaN or infinite value ("groups[i][j]"), N - k < 1 (every group a single value:
//     no within-group degrees of freedom); Welch: a group with fewer than 2 values.
//   OutOfRange: every value identical: F is 0/0, undefined (message says "undefined").
//     Welch: any constant group (its weight n/s^2 is infinite; message says "infinite"
//     when every group is).
// Perfect separation (classic: every group constant, the means differ) is a result, not an
// error: ss_within = ms_within = 0, F = +inf, p = 0, as scipy.stats.f_oneway answers
// (1.10: "returns (inf, 0)" with a ConstantInputWarning). JSON writers must spell F
// themselves (server/model/model_json.cpp writes the string "inf").
Result<AnovaTable> OneWayAnova(std::span<const std::vector<double>> groups,
                               const AnovaOptions& options = {});

// ---------------------------------------------------------------------------------------
// Post-hoc pairwise comparisons
// ---------------------------------------------------------------------------------------

enum class PosthocMethod {
  // Tukey-Kramer HSD: q = |m_a - m_b| / sqrt(MSE/2 * (1/n_a + 1/n_b)), df = N - k,
  // p_adj = P(Q_{k,df} > q) (scipy.stats.tukey_hsd).
  kTukeyKramer,
  // Games-Howell (1976), for unequal variances: q = |m_a - m_b| /
  // sqrt((s_a^2/n_a + s_b^2/n_b)/2), Welch-Satterthwaite df per pair, p_adj = P(Q_{k,df} > q).
  kGamesHowell,
};
std::string_view PosthocMethodName(PosthocMethod method);  // "tukey-kramer", "games-howell"

enum class PairSet {
  kAll,       // every pair a < b
  kAdjacent,  // (0,1), (1,2), ..., (k-2,k-1): enough to decide a binning
};

struct PosthocOptions {
  PosthocMethod method = PosthocMethod::kTukeyKramer;
  PairSet pairs = PairSet::kAll;
  // A pair is `significant` when p_adj < alpha. In (0, 1).
  double alpha = 0.05;
  Status Validate() const;
};

struct PairwiseComparison {
  std::int64_t a = 0, b = 0;  // group indices, a < b
  double diff = 0.0;          // mean_a - mean_b (scipy tukey_hsd's `statistic[a, b]`)
  double se = 0.0;            // the denominator of q
  double q = 0.0;             // studentized range statistic |diff| / se
  double df = 0.0;            // degrees of freedom of the reference distribution
  double p_adj = 1.0;         // P(Q_{k,df} > q), adjusted for all k(k-1)/2 comparisons
  bool significant = false;   // p_adj < alpha
};

struct PosthocTable {
  PosthocMethod method = PosthocMethod::kTukeyKramer;
  std::int64_t groups = 0;  // k, the number of means in the family
  double mse = 0.0;         // pooled within-group mean square (Tukey-Kramer); 0 for G-H
  double alpha = 0.05;
  std::vector<PairwiseComparison> pairs;  // ordered by (a, b)
};

// Pairwise comparisons of the group means, p-values from the studentized range
// distribution (smiled/studentized_range.h, our own quadrature).
// Errors: as OneWayAnova's (InvalidArgument for < 2 groups, empty groups, non-finite values,
// N - k < 1; Games-Howell: a group with < 2 values). OutOfRange when a q would be
// undefined: Tukey-Kramer with MSE = 0 and a pair of equal means (every value identical,
// or two constant groups at the same value), Games-Howell with both groups of a pair
// constant. Tukey-Kramer with MSE = 0 (perfect separation) and different means: q = +inf,
// p_adj = 0, significant, consistent with the ANOVA's F = +inf.
Result<PosthocTable> Posthoc(std::span<const std::vector<double>> groups,
                             const PosthocOptions& options = {});

}  // namespace smiled

#endif  // SMILED_STATS_H_
