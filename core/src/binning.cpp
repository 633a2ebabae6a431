// Optimal 1-D partition and rebinning (DESIGN §3); see smiled/binning.h.
#include "smiled/binning.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <set>
#include <string>
#include <unordered_set>
#include <utility>

#include "format.h"

namespace smiled {
namespace {

std::string Num(double x) { return FormatShort(x); }

// Weighted prefix sums over the distinct values, shifted by a central value so that the
// sum-of-squares formula S2 - S1^2/W loses little to cancellation (as Ckmeans.1d.dp does).
class SegmentCost {
 public:
  SegmentCost(const std::vector<double>& values, const std::vector<double>& weights) {
    const std::size_t d = values.size();
    const double shift = values[d / 2];
    w_.assign(d + 1, 0.0);
    s1_.assign(d + 1, 0.0);
    s2_.assign(d + 1, 0.0);
    for (std::size_t i = 0; i < d; ++i) {
      const double x = values[i] - shift;
      w_[i + 1] = w_[i] + weights[i];
      s1_[i + 1] = s1_[i] + weights[i] * x;
      s2_[i + 1] = s2_[i] + weights[i] * x * x;
    }
  }
  // Within sum of squares of distinct values j..i (inclusive), with their multiplicities.
  double operator()(std::size_t j, std::size_t i) const {
    const double w = w_[i + 1] - w_[j];
    const double s = s1_[i + 1] - s1_[j];
    return std::max(0.0, (s2_[i + 1] - s2_[j]) - s * s / w);
  }

 private:
  std::vector<double> w_, s1_, s2_;
};

// Fills row q (q+1 clusters) of the DP for i in [ilo, ihi], knowing the optimal start of the
// last cluster lies in [jlo, jhi] (it is monotone in i because the segment cost satisfies
// the quadrangle inequality; Ckmeans.1d.dp's fill_row_q_log_linear).
// D[q][i] = min_{q <= j <= i} D[q-1][j-1] + cost(j, i); ties go to the smallest j.
void FillRow(const SegmentCost& cost, std::vector<std::vector<double>>& dp,
             std::vector<std::vector<std::size_t>>& arg, std::size_t q, std::size_t ilo,
             std::size_t ihi, std::size_t jlo, std::size_t jhi) {
  if (ilo > ihi) return;
  const std::size_t mid = ilo + (ihi - ilo) / 2;
  double best = std::numeric_limits<double>::infinity();
  std::size_t best_j = std::max(jlo, q);
  const std::size_t j_end = std::min(jhi, mid);
  for (std::size_t j = std::max(jlo, q); j <= j_end; ++j) {
    const double c = dp[q - 1][j - 1] + cost(j, mid);
    if (c < best) {
      best = c;
      best_j = j;
    }
  }
  dp[q][mid] = best;
  arg[q][mid] = best_j;
  if (mid > ilo) FillRow(cost, dp, arg, q, ilo, mid - 1, jlo, best_j);
  FillRow(cost, dp, arg, q, mid + 1, ihi, best_j, jhi);
}

Status CheckSorted(std::span<const double> v) {
  if (v.empty()) return Status::InvalidArgument("no values", "values");
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      return Status::InvalidArgument("must be finite", "values[" + std::to_string(i) + "]");
    }
    if (i > 0 && v[i] < v[i - 1]) {
      return Status::InvalidArgument("values must be sorted ascending",
                                     "values[" + std::to_string(i) + "]");
    }
  }
  return Status::Ok();
}

// Exact per-cluster statistics over the original values (two-pass).
void FillClusterStats(std::span<const double> v, Partition& p) {
  p.lower.clear();
  p.upper.clear();
  p.mean.clear();
  p.within_ss.clear();
  p.total_within_ss = 0.0;
  for (std::size_t c = 0; c + 1 < p.begin.size(); ++c) {
    const std::size_t a = p.begin[c];
    const std::size_t b = p.begin[c + 1];
    double sum = 0.0;
    for (std::size_t i = a; i < b; ++i) sum += v[i];
    double mean = sum / static_cast<double>(b - a);
    double ss = 0.0;
    if (v[a] == v[b - 1]) {
      mean = v[a];  // one distinct value: exactly, without the rounding of sum / n
    } else {
      for (std::size_t i = a; i < b; ++i) ss += (v[i] - mean) * (v[i] - mean);
    }
    p.lower.push_back(v[a]);
    p.upper.push_back(v[b - 1]);
    p.mean.push_back(mean);
    p.within_ss.push_back(ss);
    p.total_within_ss += ss;
  }
}

}  // namespace

Result<std::vector<Partition>> OptimalPartitions(std::span<const double> sorted_values,
                                                 std::int64_t k_max) {
  if (Status s = CheckSorted(sorted_values); !s.ok()) return Unexpected(std::move(s));
  if (k_max < 1) {
    return Unexpected(
        Status::InvalidArgument("must be >= 1, got " + std::to_string(k_max), "k_max"));
  }
  // Distinct values with multiplicities, and where each starts in the input.
  std::vector<double> values, weights;
  std::vector<std::size_t> starts;
  for (std::size_t i = 0; i < sorted_values.size(); ++i) {
    if (i == 0 || sorted_values[i] != sorted_values[i - 1]) {
      values.push_back(sorted_values[i]);
      weights.push_back(0.0);
      starts.push_back(i);
    }
    weights.back() += 1.0;
  }
  const std::size_t d = values.size();
  const std::size_t rows = std::min(static_cast<std::size_t>(k_max), d);
  // The DP keeps rows * d doubles and indices; refuse what would not fit comfortably.
  constexpr std::size_t kMaxCells = std::size_t{1} << 27;  // ~2 GiB of tables
  if (rows > kMaxCells / d) {
    return Unexpected(Status::ResourceExhausted("partition table of " + std::to_string(rows) +
                                                " x " + std::to_string(d) +
                                                " cells is too large; lower k_max"));
  }
  const SegmentCost cost(values, weights);

  std::vector<std::vector<double>> dp(rows, std::vector<double>(d, 0.0));
  std::vector<std::vector<std::size_t>> arg(rows, std::vector<std::size_t>(d, 0));
  for (std::size_t i = 0; i < d; ++i) dp[0][i] = cost(0, i);
  for (std::size_t q = 1; q < rows; ++q) FillRow(cost, dp, arg, q, q, d - 1, q, d - 1);

  std::vector<Partition> out;
  out.reserve(rows);
  for (std::size_t k = 1; k <= rows; ++k) {
    Partition p;
    p.k = static_cast<std::int64_t>(k);
    p.k_requested = p.k;
    std::vector<std::size_t> first_distinct(k);
    std::size_t i = d - 1;
    for (std::size_t q = k; q-- > 0;) {
      const std::size_t j = q == 0 ? 0 : arg[q][i];
      first_distinct[q] = j;
      if (q > 0) i = j - 1;
    }
    for (std::size_t c = 0; c < k; ++c) p.begin.push_back(starts[first_distinct[c]]);
    p.begin.push_back(sorted_values.size());
    FillClusterStats(sorted_values, p);
    out.push_back(std::move(p));
  }
  return out;
}

Result<Partition> OptimalPartition(std::span<const double> sorted_values, std::int64_t k) {
  auto all = OptimalPartitions(sorted_values, k);
  if (!all) return Unexpected(all.error());
  Partition p = std::move(all->back());
  p.k_requested = k;
  return p;
}

// ---- Rebin ---------------------------------------------------------------------------------

Status RebinOptions::Validate() const {
  if (k_max < 2) {
    return Status::InvalidArgument("must be >= 2, got " + std::to_string(k_max), "k_max");
  }
  if (k_max > 64) {
    return Status::InvalidArgument("must be <= 64, got " + std::to_string(k_max), "k_max");
  }
  if (!(alpha > 0.0 && alpha < 1.0)) {
    return Status::InvalidArgument("must be in (0, 1), got " + Num(alpha), "alpha");
  }
  if (Status s = AnovaOptions{anova}.Validate(); !s.ok()) return s.WithFieldPrefix("anova");
  if (Status s = PosthocOptions{posthoc, PairSet::kAll, alpha}.Validate(); !s.ok()) {
    return s.WithFieldPrefix("posthoc");
  }
  if (Status s = selection.test.Validate(); !s.ok()) return s.WithFieldPrefix("selection");
  for (const auto& [k, names] : labels) {
    const std::string field = "labels[" + std::to_string(k) + "]";
    if (k < 2) return Status::InvalidArgument("k must be >= 2", field);
    if (static_cast<std::int64_t>(names.size()) != k) {
      return Status::InvalidArgument(
          "needs exactly " + std::to_string(k) + " labels, got " + std::to_string(names.size()),
          field);
    }
    std::set<std::string> unique(names.begin(), names.end());
    if (unique.size() != names.size() || unique.count("") != 0) {
      return Status::InvalidArgument("labels must be distinct and non-empty", field);
    }
  }
  return Status::Ok();
}

std::vector<std::string> RebinOptions::LabelsFor(std::int64_t k) const {
  if (auto it = labels.find(k); it != labels.end()) return it->second;
  std::vector<std::string> out;
  for (std::int64_t i = 0; i < k; ++i) out.push_back("bin" + std::to_string(i));
  return out;
}

std::string_view KDecisionName(KDecision d) {
  return d == KDecision::kClassic ? "classic" : "selection-aware";
}

std::string_view NoiseModelName(NoiseModel m) {
  return m == NoiseModel::kOwnSd ? "own-sd" : "pooled-sd";
}

namespace {

Status CheckFaces(std::span<const FaceMean> faces) {
  std::unordered_set<std::string_view> seen;
  for (std::size_t i = 0; i < faces.size(); ++i) {
    const std::string field = "faces[" + std::to_string(i) + "]";
    const FaceMean& f = faces[i];
    if (f.id.empty()) return Status::InvalidArgument("empty id", field + ".id");
    if (!seen.insert(f.id).second) {
      return Status::InvalidArgument("duplicate id '" + f.id + "'", field + ".id");
    }
    if (!std::isfinite(f.mean)) return Status::InvalidArgument("must be finite", field + ".mean");
    if (f.n < 0) return Status::InvalidArgument("must be >= 0", field + ".n");
    if (!std::isnan(f.sd) && !(std::isfinite(f.sd) && f.sd >= 0.0)) {
      return Status::InvalidArgument("must be finite and >= 0 (NaN: unknown)", field + ".sd");
    }
  }
  return Status::Ok();
}

// se_i for the selection-aware null, in `order`; empty with a note when the faces do not
// carry what the noise model needs.
std::vector<double> NullSe(std::span<const FaceMean> faces, std::span<const std::size_t> order,
                           NoiseModel model, std::string& note) {
  double ss = 0.0, df = 0.0;
  for (std::size_t i = 0; i < faces.size(); ++i) {
    const FaceMean& f = faces[i];
    if (f.n == 0) {
      note = "faces[" + std::to_string(i) + "] ('" + f.id +
             "') has no response count: the classic decision is used";
      return {};
    }
    if (f.n >= 2 && !std::isnan(f.sd)) {
      ss += static_cast<double>(f.n - 1) * f.sd * f.sd;
      df += static_cast<double>(f.n - 1);
    }
  }
  const double pooled = df > 0.0 ? std::sqrt(ss / df) : 0.0;
  if (!(pooled > 0.0)) {
    note =
        "no within-face spread of the responses (pooled sd 0 or unknown): the classic "
        "decision is used";
    return {};
  }
  std::vector<double> se;
  se.reserve(order.size());
  for (std::size_t idx : order) {
    const FaceMean& f = faces[idx];
    const double root_n = std::sqrt(static_cast<double>(f.n));
    const bool own = model == NoiseModel::kOwnSd && f.n >= 2 && !std::isnan(f.sd) && f.sd > 0.0;
    se.push_back((own ? f.sd : pooled) / root_n);
  }
  return se;
}

// The selection-aware state of one Rebin call: the ANOVA's Monte Carlo p of every k from
// one set of one-mean null draws, computed on first use.
class SelectionState {
 public:
  SelectionState(std::span<const double> sorted, std::vector<double> se,
                 const std::vector<Partition>& parts, const SelectionOptions& options, double alpha)
      : sorted_(sorted), se_(std::move(se)), parts_(parts), options_(options) {
    adjacent_options_ = options.test;
    adjacent_options_.stop_after = StopAfter(options.test, alpha);
  }

  // The adjacent tests' h: at least ceil(alpha (B + 1)), so that a test that stops could not
  // have rejected with all B draws (SelectionTestOptions::stop_after), and at most B.
  static std::int64_t StopAfter(const SelectionTestOptions& test, double alpha) {
    if (test.stop_after == 0) return 0;
    const auto bound =
        static_cast<std::int64_t>(std::ceil(alpha * static_cast<double>(test.draws + 1)));
    return std::min(test.draws, std::max(test.stop_after, bound));
  }

  Result<MonteCarloP> Anova(std::int64_t k) {
    if (anova_.empty()) {
      const auto k_top = static_cast<std::int64_t>(parts_.size());  // min(k_max, distinct)
      std::vector<double> observed;
      for (std::int64_t q = 2; q <= k_top; ++q) {
        auto sep = SeparationOf(sorted_, se_, parts_[static_cast<std::size_t>(q - 1)].begin);
        if (!sep) return Unexpected(sep.error());
        observed.push_back(sep->f_se);
      }
      auto p = AnovaSelectionTests(se_, observed, k_top, options_.test);
      if (!p) return Unexpected(p.error());
      anova_ = std::move(*p);
    }
    return anova_[static_cast<std::size_t>(k - 2)];
  }

  Result<AdjacentSelection> Adjacent(std::int64_t k) const {
    return AdjacentSelectionTests({sorted_, se_, parts_[static_cast<std::size_t>(k - 1)].begin},
                                  adjacent_options_);
  }
  std::int64_t stop_after() const { return adjacent_options_.stop_after; }

 private:
  std::span<const double> sorted_;
  std::vector<double> se_;
  const std::vector<Partition>& parts_;
  const SelectionOptions& options_;
  SelectionTestOptions adjacent_options_;
  std::vector<MonteCarloP> anova_;
};

struct KContext {
  std::int64_t k = 0;
  const Partition* part = nullptr;
  std::vector<std::vector<double>> groups;
  std::vector<std::string> labels;
  std::string prefix, alpha_text;
};

// The classic tests of k. Returns the rejection when they are not computable, or when the
// classic rule decides and rejects; fills anova / adjacent otherwise.
std::optional<KRejection> ClassicTests(const KContext& c, const RebinOptions& options, bool decides,
                                       AnovaTable& anova, PosthocTable& adjacent) {
  KRejection rejection;
  rejection.k = c.k;
  auto a = OneWayAnova(c.groups, AnovaOptions{options.anova});
  if (!a) {
    rejection.cause = RejectionCause::kTestUndefined;
    rejection.message = c.prefix + "ANOVA not computable: " + a.error().message();
    return rejection;
  }
  rejection.anova_p = a->p;
  if (decides && !(a->p < options.alpha)) {
    rejection.cause = RejectionCause::kAnovaNotSignificant;
    rejection.message = c.prefix + "ANOVA p=" + Num(a->p) + " >= " + c.alpha_text;
    return rejection;
  }
  auto adj = Posthoc(c.groups, PosthocOptions{options.posthoc, PairSet::kAdjacent, options.alpha});
  if (!adj) {
    rejection.cause = RejectionCause::kTestUndefined;
    rejection.message = c.prefix + "post-hoc not computable: " + adj.error().message();
    return rejection;
  }
  anova = *a;
  adjacent = std::move(*adj);
  if (!decides) return std::nullopt;
  std::string failing;
  for (const PairwiseComparison& p : adjacent.pairs) {
    if (p.significant) continue;
    if (!failing.empty()) failing += "; ";
    failing += c.labels[static_cast<std::size_t>(p.a)] + " vs " +
               c.labels[static_cast<std::size_t>(p.b)] + " p_adj=" + Num(p.p_adj) +
               " >= " + c.alpha_text;
  }
  if (failing.empty()) return std::nullopt;
  rejection.cause = RejectionCause::kAdjacentPairNotSignificant;
  rejection.message = c.prefix + failing;
  return rejection;
}

// The selection-aware tests of k (the classic ones passed as computable). Returns the
// rejection, or nullopt with `tests` filled when k qualifies.
Result<std::optional<KRejection>> SelectionTests(const KContext& c, const RebinOptions& options,
                                                 SelectionState& state, const AnovaTable& anova,
                                                 const PosthocTable& adjacent,
                                                 SelectionTestResult& tests) {
  KRejection rejection;
  rejection.k = c.k;
  rejection.anova_p = anova.p;
  auto a = state.Anova(c.k);
  if (!a) return Unexpected(a.error());
  rejection.anova_p_selection = a->p;
  if (a->p > options.alpha) {
    rejection.cause = RejectionCause::kSelectionAnovaNotSignificant;
    rejection.message = c.prefix + "selection-aware ANOVA p=" + Num(a->p) + " > " + c.alpha_text +
                        " (classic p=" + Num(anova.p) + ")";
    if (static_cast<double>(a->draws + 1) * options.alpha < 1.0) {
      rejection.message += "; with " + std::to_string(a->draws) + " draws no p is below " +
                           Num(1.0 / static_cast<double>(a->draws + 1)) +
                           ": raise selection draws to at least 1/alpha - 1";
    }
    return std::optional<KRejection>(std::move(rejection));
  }
  auto adj = state.Adjacent(c.k);
  if (!adj) return Unexpected(adj.error());
  // A stopped sequential test is decided by the pair(s) that reached h exceedances (the
  // weakest); the other pairs' p over the same L draws are indicative only, so the detail
  // names the deciding pair(s), not every pair above alpha.
  const auto stopped = std::find_if(adj->pairs.begin(), adj->pairs.end(),
                                    [](const MonteCarloP& p) { return p.stopped; });
  const bool sequential = stopped != adj->pairs.end();
  std::string failing;
  if (!adj->pairs.empty()) rejection.adjacent_draws = adj->pairs.front().draws;
  for (std::size_t i = 0; i < adj->pairs.size(); ++i) {
    rejection.adjacent_p_selection.push_back(adj->pairs[i].p);
    if (adj->pairs[i].p <= options.alpha || (sequential && !adj->pairs[i].stopped)) continue;
    if (!failing.empty()) failing += "; ";
    failing += c.labels[i] + " vs " + c.labels[i + 1] + " p_selection=" + Num(adj->pairs[i].p) +
               " > " + c.alpha_text + " (classic p_adj=" + Num(adjacent.pairs[i].p_adj) + ")";
  }
  if (sequential) {
    failing += "; sequential test: stopped at exceedance " + std::to_string(stopped->exceed) +
               " after " + std::to_string(stopped->draws) + " of " +
               std::to_string(options.selection.test.draws) + " draws";
  }
  if (!failing.empty()) {
    rejection.cause = RejectionCause::kSelectionAdjacentNotSignificant;
    rejection.message = c.prefix + failing;
    return std::optional<KRejection>(std::move(rejection));
  }
  tests.k = c.k;
  tests.anova = *a;
  tests.adjacent = std::move(adj->pairs);
  tests.adjacent_null = std::move(adj->null);
  return std::optional<KRejection>();
}

}  // namespace

Result<RebinResult> Rebin(std::span<const FaceMean> faces, const RebinOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(std::move(s));
  if (Status s = CheckFaces(faces); !s.ok()) return Unexpected(std::move(s));

  RebinResult out;
  // Order by (mean, id): deterministic whatever the input order.
  std::vector<std::size_t> order(faces.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    if (faces[a].mean != faces[b].mean) return faces[a].mean < faces[b].mean;
    return faces[a].id < faces[b].id;
  });
  std::vector<double> sorted(faces.size());
  for (std::size_t i = 0; i < order.size(); ++i) sorted[i] = faces[order[i]].mean;

  std::vector<Partition> partitions;
  std::size_t distinct = 0;
  if (!sorted.empty()) {
    auto p = OptimalPartitions(sorted, options.k_max);
    if (!p) return Unexpected(p.error());
    partitions = std::move(*p);
    distinct = static_cast<std::size_t>(std::unique(sorted.begin(), sorted.end()) -
                                        sorted.begin());  // sorted is scratch now
    for (std::size_t i = 0; i < order.size(); ++i) sorted[i] = faces[order[i]].mean;
  }

  out.decided_by = options.selection.decision;
  std::vector<double> se;
  if (out.decided_by == KDecision::kSelectionAware && distinct >= 2) {
    se = NullSe(faces, order, options.selection.noise, out.selection_note);
    if (se.empty()) out.decided_by = KDecision::kClassic;
  }
  const bool selection = out.decided_by == KDecision::kSelectionAware;
  if (selection) {
    out.draws = options.selection.test.draws;
    out.seed = options.selection.test.seed;
  }
  SelectionState state(sorted, se, partitions, options.selection, options.alpha);
  if (selection) out.stop_after = state.stop_after();

  const std::string alpha_text = "alpha=" + Num(options.alpha);
  for (std::int64_t k = options.k_max; k >= 2; --k) {
    KContext c;
    c.k = k;
    c.prefix = "k=" + std::to_string(k) + ": ";
    c.alpha_text = alpha_text;
    if (static_cast<std::size_t>(k) > distinct) {
      KRejection rejection;
      rejection.k = k;
      rejection.cause = RejectionCause::kTooFewDistinctMeans;
      rejection.message = c.prefix + "only " + std::to_string(distinct) + " distinct face mean" +
                          (distinct == 1 ? "" : "s") + " among " + std::to_string(faces.size()) +
                          " face" + (faces.size() == 1 ? "" : "s");
      out.rejected.push_back(std::move(rejection));
      continue;
    }
    c.part = &partitions[static_cast<std::size_t>(k - 1)];
    c.groups.resize(static_cast<std::size_t>(k));
    for (std::size_t g = 0; g < c.groups.size(); ++g) {
      c.groups[g].assign(sorted.begin() + static_cast<std::ptrdiff_t>(c.part->begin[g]),
                         sorted.begin() + static_cast<std::ptrdiff_t>(c.part->begin[g + 1]));
    }
    c.labels = options.LabelsFor(k);

    AnovaTable anova;
    PosthocTable adjacent;
    if (auto r = ClassicTests(c, options, !selection, anova, adjacent)) {
      out.rejected.push_back(std::move(*r));
      continue;
    }
    SelectionTestResult tests;
    if (selection) {
      auto r = SelectionTests(c, options, state, anova, adjacent, tests);
      if (!r) return Unexpected(r.error());
      if (*r) {
        out.rejected.push_back(std::move(**r));
        continue;
      }
    }
    // k qualifies: the full table and the bins.
    auto all = Posthoc(c.groups, PosthocOptions{options.posthoc, PairSet::kAll, options.alpha});
    if (!all) return Unexpected(all.error());  // cannot fail where the adjacent pairs did not
    out.k = k;
    out.anova = anova;
    for (const PairwiseComparison& p : all->pairs) {
      BinPair pair{c.labels[static_cast<std::size_t>(p.a)], c.labels[static_cast<std::size_t>(p.b)],
                   p, std::nullopt};
      if (selection && p.b == p.a + 1) {
        pair.p_selection = tests.adjacent[static_cast<std::size_t>(p.a)].p;
      }
      out.pairs.push_back(std::move(pair));
    }
    out.posthoc = std::move(*all);
    if (selection) out.selection = std::move(tests);
    for (std::size_t g = 0; g < c.groups.size(); ++g) {
      Bin bin;
      bin.index = static_cast<std::int64_t>(g);
      bin.label = c.labels[g];
      bin.lower = c.part->lower[g];
      bin.upper = c.part->upper[g];
      bin.mean = c.part->mean[g];
      for (std::size_t i = c.part->begin[g]; i < c.part->begin[g + 1]; ++i) {
        bin.face_ids.push_back(faces[order[i]].id);
      }
      out.bins.push_back(std::move(bin));
    }
    return out;
  }

  if (faces.empty()) {
    out.reason = "no used faces";
  } else {
    out.reason = "no k in [2, " + std::to_string(options.k_max) + "] is significant at " +
                 alpha_text + " (" + std::to_string(faces.size()) + " used face" +
                 (faces.size() == 1 ? "" : "s") + "): ";
    for (std::size_t i = 0; i < out.rejected.size(); ++i) {
      if (i > 0) out.reason += " | ";
      out.reason += out.rejected[i].message;
    }
  }
  return out;
}

}  // namespace smiled
