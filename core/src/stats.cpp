// Survey statistics: aggregates, suppression, one-way ANOVA, post-hoc tests (DESIGN §3).
#include "smiled/stats.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <unordered_set>
#include <utility>

#include <boost/math/distributions/fisher_f.hpp>

#include "format.h"
#include "smiled/studentized_range.h"

namespace smiled {
namespace {

std::string Num(double x) { return FormatShort(x); }

std::string Index(std::size_t i) {
  // Appended piecewise: GCC 12 warns (-Wrestrict, a false positive) on "[" + std::string.
  std::string out(1, '[');
  out += std::to_string(i);
  out += ']';
  return out;
}

// Upper tail of F(d1, d2) at f via the complement of Boost.Math's CDF (exact for small p).
double FUpperTail(double f, double d1, double d2) {
  if (std::isinf(f)) return 0.0;
  return boost::math::cdf(boost::math::complement(boost::math::fisher_f(d1, d2), f));
}

// Per-group n, mean (two-pass), M2 and "all values equal". Means are of the values minus
// a common shift (the first value), so differences of means keep their digits when the
// data sit on a large offset (face means near 1e6 differing by 1e-3); add `shift` back for
// display.
struct GroupMoments {
  double n = 0.0;
  double mean = 0.0;  // of x - shift
  double m2 = 0.0;
  bool constant = true;
};

struct AllMoments {
  double shift = 0.0;
  std::vector<GroupMoments> groups;
};

// Validates groups (>= 2, non-empty, finite) and returns their moments.
Result<AllMoments> Moments(std::span<const std::vector<double>> groups) {
  if (groups.size() < 2) {
    return Unexpected(Status::InvalidArgument(
        "need at least 2 groups, got " + std::to_string(groups.size()), "groups"));
  }
  AllMoments out;
  out.groups.resize(groups.size());
  for (std::size_t g = 0; g < groups.size(); ++g) {
    const std::vector<double>& x = groups[g];
    if (x.empty()) {
      return Unexpected(Status::InvalidArgument("group is empty", "groups" + Index(g)));
    }
    for (std::size_t i = 0; i < x.size(); ++i) {
      if (!std::isfinite(x[i])) {
        return Unexpected(Status::InvalidArgument("value is " + Num(x[i]) + ", must be finite",
                                                  "groups" + Index(g) + Index(i)));
      }
    }
  }
  out.shift = groups.front().front();
  for (std::size_t g = 0; g < groups.size(); ++g) {
    const std::vector<double>& x = groups[g];
    GroupMoments& m = out.groups[g];
    m.n = static_cast<double>(x.size());
    double sum = 0.0;
    for (double v : x) sum += v - out.shift;
    m.mean = sum / m.n;
    // Second pass with a compensation term (Chan, Golub & LeVeque's corrected two-pass).
    double ss = 0.0;
    double comp = 0.0;
    for (double v : x) {
      const double d = (v - out.shift) - m.mean;
      ss += d * d;
      comp += d;
      if (v != x.front()) m.constant = false;
    }
    if (m.constant) {
      m.mean = x.front() - out.shift;
    } else {
      m.m2 = std::max(0.0, ss - comp * comp / m.n);
      m.mean += comp / m.n;
    }
  }
  return out;
}

struct Pooled {
  double n_total = 0.0;
  double grand_mean = 0.0;
  double ss_between = 0.0;
  double ss_within = 0.0;
  bool all_constant = true;
  bool all_identical = true;
};

Pooled Pool(std::span<const std::vector<double>> groups, const std::vector<GroupMoments>& m) {
  // grand_mean is of the shifted values, like the group means.
  Pooled p;
  double sum = 0.0;
  for (const GroupMoments& g : m) {
    p.n_total += g.n;
    sum += g.n * g.mean;
    p.ss_within += g.m2;
    p.all_constant = p.all_constant && g.constant;
  }
  p.grand_mean = sum / p.n_total;
  for (const GroupMoments& g : m) {
    const double d = g.mean - p.grand_mean;
    p.ss_between += g.n * d * d;
  }
  const double first = groups.front().front();
  for (const std::vector<double>& x : groups) {
    for (double v : x) p.all_identical = p.all_identical && v == first;
  }
  return p;
}

Status CheckWithinDf(double n_total, std::size_t k) {
  if (n_total - static_cast<double>(k) < 1.0) {
    return Status::InvalidArgument("no within-group degrees of freedom: N = " + Num(n_total) +
                                       " values in k = " + std::to_string(k) +
                                       " groups (need N > k)",
                                   "groups");
  }
  return Status::Ok();
}

struct Prepared {
  AllMoments moments;
  Pooled pooled;
};

// What ANOVA and the post-hoc tests share: valid options (`options` is their Validate()),
// validated moments, pooled sums, N > k.
Result<Prepared> Prepare(std::span<const std::vector<double>> groups, Status options) {
  if (!options.ok()) return Unexpected(std::move(options));
  auto moments = Moments(groups);
  if (!moments) return Unexpected(moments.error());
  Prepared out{std::move(*moments), {}};
  out.pooled = Pool(groups, out.moments.groups);
  if (Status s = CheckWithinDf(out.pooled.n_total, groups.size()); !s.ok()) {
    return Unexpected(std::move(s));
  }
  return out;
}

Status ZeroWithinVariance(const Pooled& p) {
  if (p.all_identical) {
    return Status::OutOfRange(
        "F is undefined (0/0): every value is identical, so both the between- and "
        "within-group variance are zero",
        "groups");
  }
  return Status::OutOfRange(
      "F is infinite: every group is constant (zero within-group variance) but the group "
      "means differ",
      "groups");
}

}  // namespace

// ---- Aggregate -------------------------------------------------------------------------

Result<Aggregate> Aggregate::FromMoments(std::int64_t n, double mean, double m2) {
  if (n < 0) return Unexpected(Status::InvalidArgument("n must be >= 0", "n"));
  if (!std::isfinite(mean)) return Unexpected(Status::InvalidArgument("must be finite", "mean"));
  if (!std::isfinite(m2) || m2 < 0.0) {
    return Unexpected(Status::InvalidArgument("must be finite and >= 0", "m2"));
  }
  if (n == 0 && (mean != 0.0 || m2 != 0.0)) {
    return Unexpected(Status::InvalidArgument("an empty aggregate has mean = m2 = 0", "n"));
  }
  if (n == 1 && m2 != 0.0) {
    return Unexpected(Status::InvalidArgument("a single observation has m2 = 0", "m2"));
  }
  Aggregate a;
  a.n_ = n;
  a.shift_ = mean;
  a.m2_ = m2;
  return a;
}

Status Aggregate::Add(double x) {
  if (!std::isfinite(x)) {
    return Status::InvalidArgument("observation is " + Num(x) + ", must be finite");
  }
  if (n_ == 0) shift_ = x;
  // Welford (1962) on y = x - shift: mean_n = mean_{n-1} + d/n, M2_n = M2_{n-1} + d (y - mean_n).
  const double y = x - shift_;
  ++n_;
  const double d = y - offset_;
  offset_ += d / static_cast<double>(n_);
  m2_ += d * (y - offset_);
  return Status::Ok();
}

void Aggregate::Merge(const Aggregate& other) {
  if (other.n_ == 0) return;
  if (n_ == 0) {
    *this = other;
    return;
  }
  const double na = static_cast<double>(n_);
  const double nb = static_cast<double>(other.n_);
  const double n = na + nb;
  // other's mean in this aggregate's shifted frame, minus this mean.
  const double d = ((other.shift_ - shift_) + other.offset_) - offset_;
  offset_ += d * nb / n;
  m2_ += other.m2_ + d * d * na * nb / n;
  n_ += other.n_;
}

std::optional<double> Aggregate::Variance() const {
  if (n_ < 2) return std::nullopt;
  return m2_ / static_cast<double>(n_ - 1);
}

std::optional<double> Aggregate::Sd() const {
  if (n_ < 2) return std::nullopt;
  return std::sqrt(*Variance());
}

std::optional<double> Aggregate::Se() const {
  if (n_ < 2) return std::nullopt;
  return *Sd() / std::sqrt(static_cast<double>(n_));
}

// ---- percentiles and suppression ---------------------------------------------------------

Result<double> PercentileLinear(std::span<const double> sorted, double p) {
  if (sorted.empty()) return Unexpected(Status::InvalidArgument("no values", "values"));
  if (!(p >= 0.0 && p <= 100.0)) {
    return Unexpected(Status::InvalidArgument("must be in [0, 100], got " + Num(p), "p"));
  }
  for (std::size_t i = 0; i < sorted.size(); ++i) {
    if (!std::isfinite(sorted[i]) || (i > 0 && sorted[i] < sorted[i - 1])) {
      return Unexpected(
          Status::InvalidArgument("values must be finite and sorted ascending", "values"));
    }
  }
  const double h = static_cast<double>(sorted.size() - 1) * (p / 100.0);
  const double lo = std::floor(h);
  const auto i = static_cast<std::size_t>(lo);
  if (i + 1 >= sorted.size()) return sorted.back();
  const double t = h - lo;
  const double a = sorted[i];
  const double b = sorted[i + 1];
  // numpy's _lerp: a + (b - a) t, evaluated from the nearer end for t >= 0.5.
  return t >= 0.5 ? b - (b - a) * (1.0 - t) : a + (b - a) * t;
}

std::string_view FaceStatusName(FaceStatus status) {
  switch (status) {
    case FaceStatus::kUsed:
      return "used";
    case FaceStatus::kPending:
      return "pending";
    case FaceStatus::kExcluded:
      return "excluded";
  }
  return "unknown";
}

std::string_view SuppressionReasonName(SuppressionReason reason) {
  switch (reason) {
    case SuppressionReason::kNone:
      return "";
    case SuppressionReason::kTooFewResponses:
      return "too_few_responses";
    case SuppressionReason::kSeOutlier:
      return "se_outlier";
  }
  return "unknown";
}

Status SuppressionOptions::Validate() const {
  if (min_responses < 2) {
    return Status::InvalidArgument(
        "must be >= 2 (a face needs two responses for an se), got " + std::to_string(min_responses),
        "min_responses");
  }
  if (!std::isfinite(fence_multiplier) || fence_multiplier < 0.0) {
    return Status::InvalidArgument("must be finite and >= 0, got " + Num(fence_multiplier),
                                   "fence_multiplier");
  }
  return Status::Ok();
}

Result<SuppressionResult> Suppress(std::span<const FaceAggregate> faces,
                                   const SuppressionOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(std::move(s));
  std::unordered_set<std::string_view> seen;
  SuppressionResult out;
  out.faces.reserve(faces.size());
  std::vector<double> live_se;
  for (std::size_t i = 0; i < faces.size(); ++i) {
    const FaceAggregate& f = faces[i];
    if (f.id.empty()) {
      return Unexpected(Status::InvalidArgument("empty id", "faces" + Index(i) + ".id"));
    }
    if (!seen.insert(f.id).second) {
      return Unexpected(
          Status::InvalidArgument("duplicate id '" + f.id + "'", "faces" + Index(i) + ".id"));
    }
    FaceVerdict v;
    v.id = f.id;
    v.n = f.aggregate.n();
    v.mean = f.aggregate.mean();
    v.sd = f.aggregate.Sd();
    v.se = f.aggregate.Se();
    if (v.n < options.min_responses) {
      v.status = FaceStatus::kPending;
      v.reason = SuppressionReason::kTooFewResponses;
      v.message =
          "n=" + std::to_string(v.n) + " < min_responses=" + std::to_string(options.min_responses);
    } else {
      live_se.push_back(*v.se);
    }
    out.faces.push_back(std::move(v));
  }
  if (options.exclude_se_outliers && !live_se.empty()) {
    std::sort(live_se.begin(), live_se.end());
    const double q1 = *PercentileLinear(live_se, 25.0);
    const double q3 = *PercentileLinear(live_se, 75.0);
    const double fence = q3 + options.fence_multiplier * (q3 - q1);
    out.q1 = q1;
    out.q3 = q3;
    out.fence = fence;
    for (FaceVerdict& v : out.faces) {
      if (v.status == FaceStatus::kUsed && *v.se > fence) {
        v.status = FaceStatus::kExcluded;
        v.reason = SuppressionReason::kSeOutlier;
        v.message = "se=" + Num(*v.se) + " > fence=" + Num(fence) + " (Q3 " + Num(q3) + " + " +
                    Num(options.fence_multiplier) + " x IQR " + Num(q3 - q1) + ")";
      }
    }
  }
  for (const FaceVerdict& v : out.faces) {
    switch (v.status) {
      case FaceStatus::kUsed:
        ++out.used;
        break;
      case FaceStatus::kPending:
        ++out.pending;
        break;
      case FaceStatus::kExcluded:
        ++out.excluded;
        break;
    }
  }
  return out;
}

// ---- ANOVA ---------------------------------------------------------------------------------

std::string_view AnovaMethodName(AnovaMethod method) {
  return method == AnovaMethod::kWelch ? "welch" : "classic";
}

Status AnovaOptions::Validate() const {
  if (method != AnovaMethod::kClassic && method != AnovaMethod::kWelch) {
    return Status::InvalidArgument("unknown ANOVA method", "method");
  }
  return Status::Ok();
}

Result<AnovaTable> OneWayAnova(std::span<const std::vector<double>> groups,
                               const AnovaOptions& options) {
  auto prepared = Prepare(groups, options.Validate());
  if (!prepared) return Unexpected(prepared.error());
  const std::vector<GroupMoments>& m = prepared->moments.groups;
  const Pooled& pooled = prepared->pooled;
  const std::size_t k = groups.size();

  AnovaTable t;
  t.method = options.method;
  t.groups = static_cast<std::int64_t>(k);
  t.n_total = static_cast<std::int64_t>(pooled.n_total);
  t.ss_between = pooled.ss_between;
  t.ss_within = pooled.ss_within;
  t.ss_total = t.ss_between + t.ss_within;
  t.df_between = static_cast<double>(k) - 1.0;
  t.df_within = pooled.n_total - static_cast<double>(k);
  t.ms_between = t.ss_between / t.df_between;
  t.ms_within = t.ss_within / t.df_within;

  if (options.method == AnovaMethod::kClassic) {
    // Perfect separation (every group constant, the means differ): F = +inf, p = 0, as
    // scipy.stats.f_oneway answers. A clear result, not an error; 0/0 (all identical) is.
    if (pooled.all_constant && pooled.all_identical) {
      return Unexpected(ZeroWithinVariance(pooled));
    }
    t.f =
        pooled.all_constant ? std::numeric_limits<double>::infinity() : t.ms_between / t.ms_within;
    t.p = FUpperTail(t.f, t.df_between, t.df_within);
    return t;
  }

  // Welch (1951).
  const double kd = static_cast<double>(k);
  std::vector<double> w(k);
  double big_w = 0.0;
  for (std::size_t g = 0; g < k; ++g) {
    if (m[g].n < 2.0) {
      return Unexpected(Status::InvalidArgument("Welch's ANOVA needs at least 2 values per group",
                                                "groups" + Index(g)));
    }
    if (m[g].constant) {
      if (pooled.all_constant) return Unexpected(ZeroWithinVariance(pooled));
      return Unexpected(Status::OutOfRange(
          "Welch's ANOVA is undefined: the group has zero variance (infinite weight n/s^2)",
          "groups" + Index(g)));
    }
    w[g] = m[g].n / (m[g].m2 / (m[g].n - 1.0));
    big_w += w[g];
  }
  double weighted_mean = 0.0;
  for (std::size_t g = 0; g < k; ++g) weighted_mean += w[g] * m[g].mean;
  weighted_mean /= big_w;
  double a = 0.0;
  double lambda = 0.0;
  for (std::size_t g = 0; g < k; ++g) {
    const double d = m[g].mean - weighted_mean;
    a += w[g] * d * d;
    const double r = 1.0 - w[g] / big_w;
    lambda += r * r / (m[g].n - 1.0);
  }
  a /= kd - 1.0;
  const double b = 1.0 + 2.0 * (kd - 2.0) / (kd * kd - 1.0) * lambda;
  t.f = a / b;
  t.df_within = (kd * kd - 1.0) / (3.0 * lambda);
  t.p = FUpperTail(t.f, t.df_between, t.df_within);
  return t;
}

// ---- post-hoc --------------------------------------------------------------------------------

std::string_view PosthocMethodName(PosthocMethod method) {
  return method == PosthocMethod::kGamesHowell ? "games-howell" : "tukey-kramer";
}

Status PosthocOptions::Validate() const {
  if (method != PosthocMethod::kTukeyKramer && method != PosthocMethod::kGamesHowell) {
    return Status::InvalidArgument("unknown post-hoc method", "method");
  }
  if (pairs != PairSet::kAll && pairs != PairSet::kAdjacent) {
    return Status::InvalidArgument("unknown pair set", "pairs");
  }
  if (!(alpha > 0.0 && alpha < 1.0)) {
    return Status::InvalidArgument("must be in (0, 1), got " + Num(alpha), "alpha");
  }
  return Status::Ok();
}

Result<PosthocTable> Posthoc(std::span<const std::vector<double>> groups,
                             const PosthocOptions& options) {
  auto prepared = Prepare(groups, options.Validate());
  if (!prepared) return Unexpected(prepared.error());
  const std::vector<GroupMoments>& m = prepared->moments.groups;
  const Pooled& pooled = prepared->pooled;
  const std::size_t k = groups.size();

  PosthocTable t;
  t.method = options.method;
  t.groups = static_cast<std::int64_t>(k);
  t.alpha = options.alpha;
  const double kd = static_cast<double>(k);
  const double df_pooled = pooled.n_total - kd;
  if (options.method == PosthocMethod::kTukeyKramer) {
    if (pooled.all_constant && pooled.all_identical) {
      return Unexpected(ZeroWithinVariance(pooled));
    }
    t.mse = pooled.ss_within / df_pooled;  // 0 under perfect separation: q = +inf below
  } else {
    for (std::size_t g = 0; g < k; ++g) {
      if (m[g].n < 2.0) {
        return Unexpected(Status::InvalidArgument("Games-Howell needs at least 2 values per group",
                                                  "groups" + Index(g)));
      }
    }
  }

  auto compare = [&](std::size_t a, std::size_t b) -> Result<PairwiseComparison> {
    PairwiseComparison c;
    c.a = static_cast<std::int64_t>(a);
    c.b = static_cast<std::int64_t>(b);
    c.diff = m[a].mean - m[b].mean;
    if (options.method == PosthocMethod::kTukeyKramer) {
      c.se = std::sqrt(t.mse / 2.0 * (1.0 / m[a].n + 1.0 / m[b].n));
      c.df = df_pooled;
    } else {
      const double va = m[a].m2 / (m[a].n - 1.0) / m[a].n;  // s_a^2 / n_a
      const double vb = m[b].m2 / (m[b].n - 1.0) / m[b].n;
      c.se = std::sqrt((va + vb) / 2.0);
      if (va + vb > 0.0) {
        c.df = (va + vb) * (va + vb) /
               (va * va / (m[a].n - 1.0) + vb * vb / (m[b].n - 1.0));  // Welch-Satterthwaite
      }
    }
    if (!(c.se > 0.0) && c.diff != 0.0 && options.method == PosthocMethod::kTukeyKramer) {
      // MSE = 0 (perfect separation): q = +inf, p_adj = 0, like the ANOVA's F.
      c.q = std::numeric_limits<double>::infinity();
      c.p_adj = 0.0;
      c.significant = true;
      return c;
    }
    if (!(c.se > 0.0)) {
      return Unexpected(
          Status::OutOfRange("q is " + std::string(c.diff == 0.0 ? "undefined (0/0)" : "infinite") +
                                 ": both groups are constant",
                             "groups" + Index(a)));
    }
    c.q = std::abs(c.diff) / c.se;
    auto p = StudentizedRangeSf(c.q, kd, c.df);
    if (!p) return Unexpected(p.error());
    c.p_adj = *p;
    c.significant = c.p_adj < options.alpha;
    return c;
  };

  for (std::size_t a = 0; a + 1 < k; ++a) {
    const std::size_t b_end = options.pairs == PairSet::kAdjacent ? a + 2 : k;
    for (std::size_t b = a + 1; b < b_end; ++b) {
      auto c = compare(a, b);
      if (!c) return Unexpected(c.error());
      t.pairs.push_back(*c);
    }
  }
  return t;
}

}  // namespace smiled
