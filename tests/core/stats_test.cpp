// Tests of smiled/stats.h and smiled/studentized_range.h against SciPy/numpy fixtures
// written by tests/golden/make_stats_golden.py (tests/data/stats_*.json), plus closed forms
// and every error case.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <boost/math/distributions/students_t.hpp>
#include <boost/math/special_functions/beta.hpp>
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "smiled/random.h"
#include "smiled/stats.h"
#include "smiled/studentized_range.h"

namespace smiled {
namespace {

constexpr double kStatRelTol = 1e-9;  // DESIGN §3: statistics to 1e-9 relative
constexpr double kInf = std::numeric_limits<double>::infinity();

nlohmann::json LoadFixture(const std::string& name) {
  const std::string path = std::string(SMILED_TEST_DATA_DIR) + "/" + name;
  std::ifstream in(path);
  REQUIRE(in.good());
  return nlohmann::json::parse(in);
}

double AsDouble(const nlohmann::json& j) {
  if (j.is_string()) {
    const std::string s = j.get<std::string>();
    if (s == "inf") return kInf;
    if (s == "-inf") return -kInf;
    return std::numeric_limits<double>::quiet_NaN();
  }
  return j.get<double>();
}

// Largest deviations seen, printed at the end of each golden test so they can be quoted.
struct Deviation {
  double stat_rel = 0.0;  // max |a - e| / |e| over statistics
  double p_abs = 0.0;     // max |a - e| over p-values
  double p_ratio = 0.0;   // max |a - e| / (1e-6 p + 1e-11): must stay <= 1
  std::string stat_where, p_where;

  void Stat(double actual, double expected, const std::string& where) {
    const double rel =
        expected == 0.0 ? std::abs(actual) : std::abs(actual - expected) / std::abs(expected);
    if (rel > stat_rel) {
      stat_rel = rel;
      stat_where = where;
    }
    INFO(where << ": " << actual << " vs " << expected);
    CHECK(rel <= kStatRelTol);
  }
  void P(double actual, double expected, const std::string& where) {
    const double dev = std::abs(actual - expected);
    const double ratio = dev / (1e-6 * std::abs(expected) + 1e-11);
    p_abs = std::max(p_abs, dev);
    if (ratio > p_ratio) {
      p_ratio = ratio;
      p_where = where;
    }
    INFO(where << ": p " << actual << " vs " << expected);
    CHECK(ratio <= 1.0);
  }
  void Print(const char* what) const {
    std::printf(
        "[stats golden] %s: max stat rel dev %.3g (%s); max p |dev| %.3g, max p dev / "
        "(1e-6 p + 1e-11) %.3g (%s)\n",
        what, stat_rel, stat_where.c_str(), p_abs, p_ratio, p_where.c_str());
    WARN(what << ": max stat rel dev " << stat_rel << " (" << stat_where << "); max p |dev| "
              << p_abs << ", ratio to tolerance " << p_ratio << " (" << p_where << ")");
  }
};

std::vector<std::vector<double>> Groups(const nlohmann::json& j) {
  std::vector<std::vector<double>> g;
  for (const auto& grp : j) g.push_back(grp.get<std::vector<double>>());
  return g;
}

// ---- aggregates ------------------------------------------------------------------------

TEST_CASE("stats: aggregate matches numpy mean/var/sd/se", "[stats]") {
  const auto fixture = LoadFixture("stats_aggregates.json");
  Deviation dev;
  for (const auto& c : fixture["cases"]) {
    const auto values = c["values"].get<std::vector<double>>();
    Aggregate a;
    for (double v : values) REQUIRE(a.Add(v).ok());
    REQUIRE(a.n() == c["n"].get<std::int64_t>());
    dev.Stat(a.mean(), c["mean"], "mean");
    dev.Stat(*a.Variance(), c["var"], "var");
    dev.Stat(*a.Sd(), c["sd"], "sd");
    dev.Stat(*a.Se(), c["se"], "se");
  }
  dev.Print("aggregates");
}

TEST_CASE("stats: aggregate merge equals sequential adds", "[stats]") {
  Rng rng = MakeRng(7);
  for (int trial = 0; trial < 200; ++trial) {
    const auto n = static_cast<int>(UniformIndex(rng, 60));
    const auto cut =
        n == 0 ? 0 : static_cast<int>(UniformIndex(rng, static_cast<std::uint64_t>(n) + 1));
    Aggregate all, left, right;
    for (int i = 0; i < n; ++i) {
      const double x = 1.0 + std::floor(7.0 * Uniform01(rng)) + (trial % 3 == 0 ? 1e6 : 0.0);
      REQUIRE(all.Add(x).ok());
      REQUIRE((i < cut ? left : right).Add(x).ok());
    }
    Aggregate merged = left;
    merged.Merge(right);
    REQUIRE(merged.n() == all.n());
    CHECK(merged.mean() == Approx(all.mean()).epsilon(1e-14));
    CHECK(merged.m2() == Approx(all.m2()).epsilon(1e-9).margin(1e-9));
    // Merging into an empty aggregate and merging an empty one are identities.
    Aggregate empty;
    empty.Merge(all);
    CHECK(empty.m2() == all.m2());
    Aggregate same = all;
    same.Merge(Aggregate{});
    CHECK(same.mean() == all.mean());
  }
}

TEST_CASE("stats: aggregate edge cases and errors", "[stats]") {
  Aggregate a;
  CHECK_FALSE(a.Variance().has_value());
  CHECK_FALSE(a.Se().has_value());
  REQUIRE(a.Add(4.0).ok());
  CHECK(a.mean() == 4.0);
  CHECK_FALSE(a.Sd().has_value());  // n = 1: no spread
  CHECK(a.Add(std::nan("")).code() == StatusCode::kInvalidArgument);
  CHECK(a.Add(kInf).code() == StatusCode::kInvalidArgument);
  CHECK(a.n() == 1);  // unchanged by the rejected adds
  REQUIRE(a.Add(6.0).ok());
  CHECK(*a.Variance() == Approx(2.0));
  CHECK(*a.Se() == Approx(1.0));

  auto ok = Aggregate::FromMoments(3, 2.0, 8.0);
  REQUIRE(ok.has_value());
  CHECK(*ok->Variance() == 4.0);
  CHECK_FALSE(Aggregate::FromMoments(-1, 0, 0).has_value());
  CHECK_FALSE(Aggregate::FromMoments(3, std::nan(""), 0).has_value());
  CHECK_FALSE(Aggregate::FromMoments(3, 1, -1).has_value());
  CHECK_FALSE(Aggregate::FromMoments(0, 1, 0).has_value());
  CHECK_FALSE(Aggregate::FromMoments(1, 1, 0.5).has_value());
}

// ---- percentiles and suppression -----------------------------------------------------

TEST_CASE("stats: percentile matches numpy linear", "[stats]") {
  const auto fixture = LoadFixture("stats_suppression.json");
  Deviation dev;
  for (const auto& c : fixture["percentiles"]) {
    const auto x = c["values"].get<std::vector<double>>();
    const auto ps = c["p"].get<std::vector<double>>();
    const auto expect = c["expect"].get<std::vector<double>>();
    for (std::size_t i = 0; i < ps.size(); ++i) {
      auto v = PercentileLinear(x, ps[i]);
      REQUIRE(v.has_value());
      dev.Stat(*v, expect[i], "percentile");
    }
  }
  dev.Print("percentiles");
  const std::vector<double> x = {1.0, 2.0};
  CHECK_FALSE(PercentileLinear({}, 50).has_value());
  CHECK_FALSE(PercentileLinear(x, -1).has_value());
  CHECK_FALSE(PercentileLinear(x, 100.5).has_value());
  CHECK_FALSE(PercentileLinear(x, std::nan("")).has_value());
  const std::vector<double> unsorted = {2.0, 1.0};
  CHECK_FALSE(PercentileLinear(unsorted, 50).has_value());
}

// An aggregate with exactly this n and se (mean 4).
Aggregate WithSe(std::int64_t n, double se) {
  const double var = se * se * static_cast<double>(n);
  return *Aggregate::FromMoments(n, 4.0, n < 2 ? 0.0 : var * static_cast<double>(n - 1));
}

TEST_CASE("stats: suppression matches the numpy fence oracle", "[stats]") {
  const auto fixture = LoadFixture("stats_suppression.json");
  Deviation dev;
  int cases = 0;
  for (const auto& c : fixture["cases"]) {
    const auto n = c["n"].get<std::vector<std::int64_t>>();
    const auto se = c["se"].get<std::vector<double>>();
    std::vector<FaceAggregate> faces;
    for (std::size_t i = 0; i < n.size(); ++i) {
      std::string id(1, 'f');  // appended piecewise: GCC 12 -Wrestrict false positive
      id += std::to_string(i);
      faces.push_back({id, WithSe(n[i], se[i])});
    }
    SuppressionOptions opt;
    opt.min_responses = c["min_responses"];
    opt.fence_multiplier = c["fence_multiplier"];
    auto r = Suppress(faces, opt);
    REQUIRE(r.has_value());
    if (c["fence"].is_null()) {
      CHECK_FALSE(r->fence.has_value());
    } else {
      REQUIRE(r->fence.has_value());
      dev.Stat(*r->q1, c["q1"], "q1");
      dev.Stat(*r->q3, c["q3"], "q3");
      dev.Stat(*r->fence, c["fence"], "fence");
    }
    const auto status = c["status"].get<std::vector<std::string>>();
    for (std::size_t i = 0; i < n.size(); ++i) {
      INFO("case " << cases << " face " << i << " n=" << n[i] << " se=" << se[i]);
      CHECK(std::string(FaceStatusName(r->faces[i].status)) == status[i]);
      CHECK(r->faces[i].id == faces[i].id);
    }
    CHECK(r->used + r->pending + r->excluded == static_cast<std::int64_t>(n.size()));
    ++cases;
  }
  CHECK(cases == 30);
  dev.Print("suppression");
}

TEST_CASE("stats: suppression reasons, switches and errors", "[stats]") {
  std::vector<FaceAggregate> faces = {{"a", WithSe(10, 0.10)}, {"b", WithSe(10, 0.11)},
                                      {"c", WithSe(10, 0.12)}, {"d", WithSe(10, 0.13)},
                                      {"e", WithSe(10, 0.90)}, {"p", WithSe(3, 5.0)}};
  auto r = Suppress(faces);
  REQUIRE(r.has_value());
  CHECK(r->faces[4].status == FaceStatus::kExcluded);
  CHECK(r->faces[4].reason == SuppressionReason::kSeOutlier);
  CHECK(SuppressionReasonName(r->faces[4].reason) == "se_outlier");
  CHECK(r->faces[4].message.find("fence") != std::string::npos);
  CHECK(r->faces[5].status == FaceStatus::kPending);  // pending wins over a huge se
  CHECK(r->faces[5].message == "n=3 < min_responses=5");
  CHECK(r->used == 4);

  SuppressionOptions off;
  off.exclude_se_outliers = false;
  auto r2 = Suppress(faces, off);
  REQUIRE(r2.has_value());
  CHECK(r2->excluded == 0);
  CHECK_FALSE(r2->fence.has_value());

  SuppressionOptions bad;
  bad.min_responses = 1;
  CHECK(Suppress(faces, bad).error().field() == "min_responses");
  bad = {};
  bad.fence_multiplier = -1;
  CHECK(Suppress(faces, bad).error().field() == "fence_multiplier");
  faces.push_back({"a", WithSe(10, 0.1)});
  CHECK(Suppress(faces).error().message().find("duplicate") != std::string::npos);
  faces.back().id.clear();
  CHECK(Suppress(faces).error().code() == StatusCode::kInvalidArgument);
  CHECK(Suppress({}).has_value());  // no faces: nothing to do
}

// ---- ANOVA and post-hoc ------------------------------------------------------------------

TEST_CASE("stats: one-way ANOVA matches scipy f_oneway (classic) and Welch", "[stats]") {
  const auto fixture = LoadFixture("stats_anova.json");
  Deviation dev;
  for (const auto& c : fixture["cases"]) {
    const std::string name = c["name"];
    const auto groups = Groups(c["groups"]);
    auto t = OneWayAnova(groups);
    REQUIRE(t.has_value());
    const auto& e = c["classic"];
    dev.Stat(t->ss_between, e["ss_between"], name + " ss_between");
    dev.Stat(t->ss_within, e["ss_within"], name + " ss_within");
    dev.Stat(t->ms_between, e["ms_between"], name + " ms_between");
    dev.Stat(t->ms_within, e["ms_within"], name + " ms_within");
    CHECK(t->df_between == e["df_between"].get<double>());
    CHECK(t->df_within == e["df_within"].get<double>());
    dev.Stat(t->f, e["f"], name + " F");
    dev.P(t->p, e["p"], name + " p");
    if (!c["welch"].is_null()) {
      auto w = OneWayAnova(groups, {AnovaMethod::kWelch});
      REQUIRE(w.has_value());
      dev.Stat(w->f, c["welch"]["f"], name + " welch F");
      dev.Stat(w->df_within, c["welch"]["df_within"], name + " welch df");
      dev.P(w->p, c["welch"]["p"], name + " welch p");
    }
  }
  dev.Print("anova");
}

TEST_CASE("stats: Tukey-Kramer matches scipy tukey_hsd, Games-Howell its formula", "[stats]") {
  const auto fixture = LoadFixture("stats_anova.json");
  Deviation dev;
  double smallest_p = 1.0;
  for (const auto& c : fixture["cases"]) {
    const std::string name = c["name"];
    const auto groups = Groups(c["groups"]);
    auto t = Posthoc(groups);
    REQUIRE(t.has_value());
    const auto& e = c["tukey"];
    dev.Stat(t->mse, e["mse"], name + " mse");
    REQUIRE(t->pairs.size() == e["pairs"].size());
    for (std::size_t i = 0; i < t->pairs.size(); ++i) {
      const auto& pe = e["pairs"][i];
      const PairwiseComparison& pa = t->pairs[i];
      const std::string where =
          name + " (" + std::to_string(pa.a) + "," + std::to_string(pa.b) + ")";
      REQUIRE(pa.a == pe["a"].get<std::int64_t>());
      REQUIRE(pa.b == pe["b"].get<std::int64_t>());
      dev.Stat(pa.diff, pe["diff"], where + " diff");
      dev.Stat(pa.q, pe["q"], where + " q");
      CHECK(pa.df == e["df"].get<double>());
      dev.P(pa.p_adj, pe["p"], where + " p_adj");
      CHECK(pa.significant == (pa.p_adj < 0.05));
      smallest_p = std::min(smallest_p, pa.p_adj);
    }
    if (!c["games_howell"].is_null()) {
      auto g = Posthoc(groups, {PosthocMethod::kGamesHowell});
      REQUIRE(g.has_value());
      for (std::size_t i = 0; i < g->pairs.size(); ++i) {
        const auto& pe = c["games_howell"]["pairs"][i];
        dev.Stat(g->pairs[i].q, pe["q"], name + " GH q");
        dev.Stat(g->pairs[i].df, pe["df"], name + " GH df");
        dev.P(g->pairs[i].p_adj, pe["p"], name + " GH p");
      }
    }
  }
  dev.Print("posthoc");
  CHECK(smallest_p < 1e-9);  // the fixtures reach deep into the tail
}

TEST_CASE("stats: adjacent pair set", "[stats]") {
  const std::vector<std::vector<double>> g = {{1, 2, 3}, {2, 3, 4}, {5, 6, 7}, {6, 7, 9}};
  auto all = Posthoc(g);
  auto adj = Posthoc(g, {PosthocMethod::kTukeyKramer, PairSet::kAdjacent});
  REQUIRE(all.has_value());
  REQUIRE(adj.has_value());
  REQUIRE(all->pairs.size() == 6);
  REQUIRE(adj->pairs.size() == 3);
  for (const auto& p : adj->pairs) {
    CHECK(p.b == p.a + 1);
    const auto it = std::find_if(all->pairs.begin(), all->pairs.end(),
                                 [&](const auto& x) { return x.a == p.a && x.b == p.b; });
    REQUIRE(it != all->pairs.end());
    CHECK(it->p_adj == p.p_adj);
  }
}

TEST_CASE("stats: ANOVA and post-hoc error cases", "[stats]") {
  using G = std::vector<std::vector<double>>;
  auto code = [](const auto& r) { return r.error().code(); };
  // empty input and a single group
  CHECK(code(OneWayAnova(G{})) == StatusCode::kInvalidArgument);
  CHECK(OneWayAnova(G{{1, 2, 3}}).error().field() == "groups");
  CHECK(code(Posthoc(G{{1, 2, 3}})) == StatusCode::kInvalidArgument);
  // an empty group
  CHECK(OneWayAnova(G{{1, 2}, {}}).error().field() == "groups[1]");
  CHECK(Posthoc(G{{}, {1, 2}}).error().field() == "groups[0]");
  // NaN and infinity
  CHECK(OneWayAnova(G{{1, 2}, {3, std::nan("")}}).error().field() == "groups[1][1]");
  CHECK(OneWayAnova(G{{kInf, 2}, {3, 4}}).error().field() == "groups[0][0]");
  CHECK(Posthoc(G{{1, 2}, {3, -kInf}}).error().field() == "groups[1][1]");
  // no within-group degrees of freedom (each group one value)
  auto nodf = OneWayAnova(G{{1}, {2}, {3}});
  CHECK(code(nodf) == StatusCode::kInvalidArgument);
  CHECK(nodf.error().message().find("degrees of freedom") != std::string::npos);
  // zero within-group variance: perfect separation is F = +inf, p = 0 (scipy.stats.f_oneway
  // answers (inf, 0.0)); every value identical is 0/0, undefined.
  auto inf_f = OneWayAnova(G{{1, 1, 1}, {2, 2}});
  REQUIRE(inf_f.has_value());
  CHECK(std::isinf(inf_f->f));
  CHECK(inf_f->p == 0.0);
  CHECK(inf_f->ss_within == 0.0);
  CHECK(inf_f->ss_between == Approx(1.2).epsilon(1e-12));  // 3*0.4^2 + 2*0.6^2
  CHECK(inf_f->df_within == 3.0);
  auto undef_f = OneWayAnova(G{{3, 3}, {3, 3, 3}});
  CHECK(code(undef_f) == StatusCode::kOutOfRange);
  CHECK(undef_f.error().message().find("undefined") != std::string::npos);
  auto inf_q = Posthoc(G{{1, 1, 1}, {2, 2}, {4}});
  REQUIRE(inf_q.has_value());
  CHECK(inf_q->mse == 0.0);
  REQUIRE(inf_q->pairs.size() == 3);
  for (const PairwiseComparison& c : inf_q->pairs) {
    CHECK(std::isinf(c.q));
    CHECK(c.p_adj == 0.0);
    CHECK(c.significant);
  }
  // Two constant groups at the same value under MSE = 0: that pair's q is 0/0.
  CHECK(code(Posthoc(G{{1, 1}, {1, 1}, {2, 2}})) == StatusCode::kOutOfRange);
  CHECK(code(Posthoc(G{{3, 3}, {3, 3, 3}})) == StatusCode::kOutOfRange);
  // A group of one is fine for the classic ANOVA and Tukey-Kramer (df = N - k > 0) ...
  CHECK(OneWayAnova(G{{1}, {2, 3}, {4, 6}}).has_value());
  CHECK(Posthoc(G{{1}, {2, 3}, {4, 6}}).has_value());
  // ... but not for Welch / Games-Howell, which need a variance per group.
  CHECK(OneWayAnova(G{{1}, {2, 3}, {4, 6}}, {AnovaMethod::kWelch}).error().field() == "groups[0]");
  CHECK(Posthoc(G{{1}, {2, 3}, {4, 6}}, {PosthocMethod::kGamesHowell}).error().field() ==
        "groups[0]");
  // Welch with one constant group: infinite weight
  CHECK(code(OneWayAnova(G{{1, 1}, {2, 3}, {4, 6}}, {AnovaMethod::kWelch})) ==
        StatusCode::kOutOfRange);
  // Games-Howell with both groups of a pair constant
  CHECK(code(Posthoc(G{{1, 1}, {2, 2}, {4, 6}}, {PosthocMethod::kGamesHowell})) ==
        StatusCode::kOutOfRange);
  // invalid options
  PosthocOptions bad;
  bad.alpha = 0.0;
  CHECK(Posthoc(G{{1, 2}, {3, 5}}, bad).error().field() == "alpha");
}

TEST_CASE("stats: ANOVA p-value is exact in the far tail", "[stats]") {
  // F large: p far below what 1 - cdf could represent. Second route: the regularised
  // incomplete beta, p = I_x(d2/2, d1/2) with x = d2 / (d2 + d1 F).
  const std::vector<std::vector<double>> g = {
      {0.0, 0.1, -0.1, 0.05}, {10.0, 10.1, 9.9, 10.05}, {20.0, 20.1, 19.9, 20.0}};
  auto t = OneWayAnova(g);
  REQUIRE(t.has_value());
  const double x = t->df_within / (t->df_within + t->df_between * t->f);
  const double expect = boost::math::ibeta(t->df_within / 2, t->df_between / 2, x);
  CHECK(t->p > 0.0);
  CHECK(t->p < 1e-15);
  CHECK(t->p == Approx(expect).epsilon(1e-12));
}

// ---- studentized range --------------------------------------------------------------------

TEST_CASE("stats: studentized range matches scipy over a (q, k, df) grid", "[stats]") {
  const auto fixture = LoadFixture("stats_studentized_range.json");
  Deviation dev;
  int points = 0;
  for (const auto& pt : fixture["points"]) {
    const double q = pt["q"], k = pt["k"];
    const double df = AsDouble(pt["df"]);
    const std::string where =
        "q=" + std::to_string(q) + " k=" + std::to_string(k) + " df=" + std::to_string(df);
    auto cdf = StudentizedRangeCdf(q, k, df);
    auto sf = StudentizedRangeSf(q, k, df);
    REQUIRE(cdf.has_value());
    REQUIRE(sf.has_value());
    dev.P(*cdf, pt["cdf"], where + " cdf");
    dev.P(*sf, pt["sf"], where + " sf");
    CHECK(std::abs(*cdf + *sf - 1.0) < 1e-12);
    ++points;
  }
  CHECK(points > 1000);
  dev.Print("studentized range");
}

TEST_CASE("stats: studentized range k=2 equals the closed forms deep in the tail", "[stats]") {
  // Range of 2 normals = |Z1 - Z2| = sqrt2 |N(0,1)|: P(Q > q) = 2 P(T_df > q / sqrt 2), with
  // T_df Student's t (normal for df = inf). Checks the upper tail far below SciPy's 1e-11.
  double worst = 0.0;
  for (double df : {1.0, 3.0, 10.0, 100.0, 1e4, 1e6, kInf}) {
    for (double q : {0.1, 1.0, 3.0, 6.0, 10.0, 15.0, 25.0, 40.0}) {
      const double x = q / std::sqrt(2.0);
      const double exact =
          std::isinf(df)
              ? std::erfc(x / std::sqrt(2.0))
              : 2.0 * boost::math::cdf(boost::math::complement(boost::math::students_t(df), x));
      if (exact < 1e-290) continue;
      auto sf = StudentizedRangeSf(q, 2.0, df);
      REQUIRE(sf.has_value());
      const double rel = std::abs(*sf - exact) / exact;
      worst = std::max(worst, rel);
      INFO("df=" << df << " q=" << q << " sf=" << *sf << " exact=" << exact);
      CHECK(rel < 1e-9);
    }
  }
  std::printf("[stats golden] studentized range k=2 closed form: max rel dev %.3g\n", worst);
  WARN("studentized range k=2 vs closed form: max rel dev " << worst);
}

TEST_CASE("stats: studentized range limits, monotonicity and errors", "[stats]") {
  CHECK(*StudentizedRangeCdf(0.0, 3, 10) == 0.0);
  CHECK(*StudentizedRangeSf(-1.0, 3, 10) == 1.0);
  CHECK(*StudentizedRangeCdf(kInf, 3, 10) == 1.0);
  CHECK(*StudentizedRangeSf(kInf, 3, 10) == 0.0);
  CHECK(*StudentizedRangeSf(1e6, 4, 50) < 1e-250);  // ~ q^-50
  CHECK(*StudentizedRangeSf(1e3, 4, kInf) == 0.0);  // bound < 1e-300
  double prev = 1.0;
  for (double q = 0.5; q < 30; q += 1.5) {
    const double sf = *StudentizedRangeSf(q, 5, 12);
    CHECK(sf <= prev);
    prev = sf;
  }
  // Large df approaches the infinite-df value.
  CHECK(*StudentizedRangeSf(4.0, 4, 1e9) ==
        Approx(*StudentizedRangeSf(4.0, 4, kInf)).epsilon(1e-7));
  CHECK_FALSE(StudentizedRangeSf(std::nan(""), 3, 10).has_value());
  CHECK(StudentizedRangeSf(1, 1.0, 10).error().field() == "k");
  CHECK(StudentizedRangeSf(1, kInf, 10).error().field() == "k");
  CHECK(StudentizedRangeCdf(1, 3, 0).error().field() == "df");
  CHECK(StudentizedRangeCdf(1, 3, std::nan("")).error().field() == "df");
}

}  // namespace
}  // namespace smiled
