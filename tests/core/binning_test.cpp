// Tests of smiled/binning.h: the optimal partition against brute force, and the choice of k.
#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <catch2/catch.hpp>

#include "smiled/binning.h"
#include "smiled/random.h"

namespace smiled {
namespace {

double Ss(const std::vector<double>& v, std::size_t a, std::size_t b) {
  double mean = 0.0;
  for (std::size_t i = a; i < b; ++i) mean += v[i];
  mean /= static_cast<double>(b - a);
  double ss = 0.0;
  for (std::size_t i = a; i < b; ++i) ss += (v[i] - mean) * (v[i] - mean);
  return ss;
}

// Minimum total within-SS over every split of v into k non-empty contiguous groups.
double BruteForce(const std::vector<double>& v, std::size_t k) {
  double best = std::numeric_limits<double>::infinity();
  std::vector<std::size_t> cuts;
  std::function<void(std::size_t, std::size_t, double)> rec = [&](std::size_t start,
                                                                  std::size_t left, double acc) {
    if (left == 1) {
      best = std::min(best, acc + Ss(v, start, v.size()));
      return;
    }
    for (std::size_t end = start + 1; end + left - 1 <= v.size(); ++end) {
      rec(end, left - 1, acc + Ss(v, start, end));
    }
  };
  rec(0, k, 0.0);
  return best;
}

std::size_t Distinct(const std::vector<double>& v) {
  std::vector<double> u = v;
  return static_cast<std::size_t>(std::unique(u.begin(), u.end()) - u.begin());
}

TEST_CASE("binning: optimal partition equals brute force (random and tied data)", "[binning]") {
  Rng rng = MakeRng(11);
  int checked = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const std::size_t n = 1 + UniformIndex(rng, 11);
    std::vector<double> v(n);
    for (double& x : v) {
      switch (trial % 3) {
        case 0:  // continuous
          x = 7.0 * Uniform01(rng);
          break;
        case 1:  // heavy ties: few distinct values
          x = static_cast<double>(UniformIndex(rng, 4));
          break;
        default:  // face-mean-like multiples of 0.2
          x = 1.0 + 0.2 * static_cast<double>(UniformIndex(rng, 31));
      }
    }
    std::sort(v.begin(), v.end());
    const auto k_max = static_cast<std::int64_t>(n);
    auto parts = OptimalPartitions(v, k_max);
    REQUIRE(parts.has_value());
    const std::size_t d = Distinct(v);
    REQUIRE(parts->size() == std::min(n, d));
    for (std::size_t k = 1; k <= n; ++k) {
      const double brute = BruteForce(v, k);
      INFO("trial " << trial << " n=" << n << " k=" << k << " d=" << d);
      if (k <= d) {
        const Partition& p = (*parts)[k - 1];
        REQUIRE(p.k == static_cast<std::int64_t>(k));
        REQUIRE(p.begin.size() == k + 1);
        CHECK(p.begin.front() == 0);
        CHECK(p.begin.back() == n);
        double recomputed = 0.0;
        for (std::size_t c = 0; c < k; ++c) {
          REQUIRE(p.begin[c] < p.begin[c + 1]);
          recomputed += Ss(v, p.begin[c], p.begin[c + 1]);
          // equal values are never split across clusters
          if (c > 0) CHECK(v[p.begin[c] - 1] < v[p.begin[c]]);
          CHECK(p.lower[c] == v[p.begin[c]]);
          CHECK(p.upper[c] == v[p.begin[c + 1] - 1]);
        }
        CHECK(p.total_within_ss == Approx(recomputed).margin(1e-12));
        CHECK(p.total_within_ss == Approx(brute).epsilon(1e-12).margin(1e-12));
      } else {
        // k > distinct values: brute force reaches 0 by splitting ties; we stop at k = d.
        CHECK(brute == Approx(0.0).margin(1e-12));
        auto single = OptimalPartition(v, static_cast<std::int64_t>(k));
        REQUIRE(single.has_value());
        CHECK(single->k == static_cast<std::int64_t>(d));
        CHECK(single->k_requested == static_cast<std::int64_t>(k));
        CHECK(single->total_within_ss == 0.0);
      }
      ++checked;
    }
  }
  CHECK(checked > 1000);
}

TEST_CASE("binning: partition scales to large n and matches a quadratic DP", "[binning]") {
  // A plain O(k n^2) DP on 400 continuous values as the oracle for the divide-and-conquer one.
  Rng rng = MakeRng(12);
  std::vector<double> v(400);
  for (double& x : v) x = Uniform01(rng) < 0.5 ? 2.0 + Uniform01(rng) : 5.0 + 0.5 * Uniform01(rng);
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  std::vector<double> prev(n), cur(n);
  for (std::size_t i = 0; i < n; ++i) prev[i] = Ss(v, 0, i + 1);
  auto parts = OptimalPartitions(v, 6);
  REQUIRE(parts.has_value());
  CHECK((*parts)[0].total_within_ss == Approx(prev[n - 1]).epsilon(1e-12));
  for (std::size_t k = 2; k <= 6; ++k) {
    for (std::size_t i = 0; i < n; ++i) {
      cur[i] = std::numeric_limits<double>::infinity();
      for (std::size_t j = k - 1; j <= i; ++j)
        cur[i] = std::min(cur[i], prev[j - 1] + Ss(v, j, i + 1));
    }
    std::swap(prev, cur);
    CHECK((*parts)[k - 1].total_within_ss == Approx(prev[n - 1]).epsilon(1e-10));
  }
}

TEST_CASE("binning: partition errors", "[binning]") {
  const std::vector<double> ok = {1, 2, 3};
  CHECK(OptimalPartitions({}, 2).error().code() == StatusCode::kInvalidArgument);
  CHECK(OptimalPartitions(ok, 0).error().field() == "k_max");
  const std::vector<double> unsorted = {2, 1};
  CHECK(OptimalPartitions(unsorted, 2).error().field() == "values[1]");
  const std::vector<double> nan = {1, std::nan("")};
  CHECK(OptimalPartitions(nan, 2).error().field() == "values[1]");
  const std::vector<double> same = {4, 4, 4};
  auto p = OptimalPartition(same, 3);
  REQUIRE(p.has_value());
  CHECK(p->k == 1);
  CHECK(p->total_within_ss == 0.0);
}

// Face means in `clusters` well-separated clumps of `per` faces each, plus noise.
std::vector<FaceMean> Clumps(int clusters, int per, double gap, double noise, std::uint64_t seed) {
  Rng rng = MakeRng(seed);
  std::vector<FaceMean> faces;
  for (int c = 0; c < clusters; ++c) {
    for (int i = 0; i < per; ++i) {
      std::string id = "f";  // appended piecewise: GCC 12 -Wrestrict false positive
      id += std::to_string(c);
      id += '_';
      id += std::to_string(i);
      faces.push_back({id, 1.0 + gap * c + noise * (Uniform01(rng) - 0.5)});
    }
  }
  return faces;
}

TEST_CASE("binning: rebin picks the largest k the data support", "[binning]") {
  // Three clear clumps: k = 4 must fail (splitting a clump gives a non-significant adjacent
  // pair), k = 3 qualifies.
  const auto faces = Clumps(3, 12, 2.0, 0.6, 1);
  auto r = Rebin(faces);
  REQUIRE(r.has_value());
  CHECK(r->k == 3);
  REQUIRE(r->bins.size() == 3);
  CHECK(r->bins[0].label == "None");
  CHECK(r->bins[1].label == "Medium");
  CHECK(r->bins[2].label == "High");
  for (const Bin& b : r->bins) CHECK(b.face_ids.size() == 12);
  CHECK(r->bins[0].face_ids.front().rfind("f0_", 0) == 0);
  CHECK(r->bins[2].upper >= r->bins[2].lower);
  CHECK(r->bins[0].upper < r->bins[1].lower);
  REQUIRE(r->anova.has_value());
  CHECK(r->anova->p < 1e-10);
  REQUIRE(r->posthoc.has_value());
  CHECK(r->posthoc->pairs.size() == 3);
  REQUIRE(r->pairs.size() == 3);
  CHECK(r->pairs[0].a == "None");
  CHECK(r->pairs[0].b == "Medium");
  REQUIRE(r->rejected.size() == 1);
  CHECK(r->rejected[0].k == 4);
  CHECK(r->rejected[0].cause == RejectionCause::kAdjacentPairNotSignificant);
  CHECK(r->rejected[0].message.rfind("k=4: ", 0) == 0);
  CHECK(r->rejected[0].message.find("p_adj=") != std::string::npos);
  CHECK(r->rejected[0].message.find(">= alpha=0.001") != std::string::npos);
  CHECK(r->rejected[0].anova_p.has_value());
  CHECK(r->reason.empty());
}

TEST_CASE("binning: rebin with k_max 8 and configured labels", "[binning]") {
  RebinOptions opt;
  opt.k_max = 6;
  opt.labels[5] = {"a", "b", "c", "d", "e"};
  const auto faces = Clumps(5, 10, 3.0, 0.5, 2);
  auto r = Rebin(faces, opt);
  REQUIRE(r.has_value());
  CHECK(r->k == 5);
  CHECK(r->bins[4].label == "e");
  CHECK(r->rejected.size() == 1);
  CHECK(opt.LabelsFor(7) ==
        std::vector<std::string>{"bin0", "bin1", "bin2", "bin3", "bin4", "bin5", "bin6"});
}

TEST_CASE("binning: rebin is deterministic and order-independent", "[binning]") {
  auto faces = Clumps(2, 15, 2.5, 0.8, 3);
  // Ties in the means, broken by id.
  faces.push_back({"zz", faces[0].mean});
  faces.push_back({"aa", faces[0].mean});
  auto a = Rebin(faces);
  std::reverse(faces.begin(), faces.end());
  auto b = Rebin(faces);
  REQUIRE(a.has_value());
  REQUIRE(b.has_value());
  REQUIRE(a->k == b->k);
  for (std::size_t i = 0; i < a->bins.size(); ++i)
    CHECK(a->bins[i].face_ids == b->bins[i].face_ids);
  CHECK(a->anova->f == b->anova->f);
}

TEST_CASE("binning: rebin with no qualifying k says why for every k", "[binning]") {
  // Six evenly spaced means: too few faces per bin for any split to reach alpha = 0.001.
  // (Many faces from one continuous clump would qualify: bins cut from the same means are
  // separated by construction, DESIGN §3.)
  std::vector<FaceMean> faces;
  for (int i = 0; i < 6; ++i)
    faces.push_back({std::string(1, static_cast<char>('a' + i)), 0.1 * i});
  auto r = Rebin(faces);
  REQUIRE(r.has_value());
  CHECK(r->k == 0);
  CHECK(r->bins.empty());
  CHECK_FALSE(r->anova.has_value());
  REQUIRE(r->rejected.size() == 3);
  CHECK(r->rejected[0].k == 4);
  CHECK(r->rejected[2].k == 2);
  CHECK(r->reason.find("no k in [2, 4] is significant") != std::string::npos);

  // Too few distinct means.
  std::vector<FaceMean> two = {{"a", 1.0}, {"b", 1.0}, {"c", 5.0}};
  auto t = Rebin(two);
  REQUIRE(t.has_value());
  REQUIRE(t->rejected.size() == 2);  // k = 4 and 3
  CHECK(t->rejected[0].cause == RejectionCause::kTooFewDistinctMeans);
  CHECK(t->rejected[0].message == "k=4: only 2 distinct face means among 3 faces");
  // k = 2 here: both bins constant, the means differ: perfect separation, F = +inf and
  // p = 0 (scipy.stats.f_oneway's answer), so k = 2 qualifies (no counts: classic rule).
  CHECK(t->k == 2);
  REQUIRE(t->anova.has_value());
  CHECK(std::isinf(t->anova->f));
  CHECK(t->anova->p == 0.0);
  REQUIRE(t->pairs.size() == 1);
  CHECK(std::isinf(t->pairs[0].comparison.q));
  CHECK(t->pairs[0].comparison.p_adj == 0.0);
  // Every mean identical: F is 0/0 at every k, reported as undefined.
  std::vector<FaceMean> same = {{"a", 3.0}, {"b", 3.0}, {"c", 3.0}};
  auto u = Rebin(same);
  REQUIRE(u.has_value());
  CHECK(u->k == 0);

  auto none = Rebin({});
  REQUIRE(none.has_value());
  CHECK(none->k == 0);
  CHECK(none->reason == "no used faces");
}

TEST_CASE("binning: rebin with Welch and Games-Howell", "[binning]") {
  RebinOptions opt;
  opt.anova = AnovaMethod::kWelch;
  opt.posthoc = PosthocMethod::kGamesHowell;
  const auto faces = Clumps(3, 12, 2.0, 0.6, 5);
  auto r = Rebin(faces, opt);
  REQUIRE(r.has_value());
  CHECK(r->k >= 3);
  REQUIRE(r->anova.has_value());
  CHECK(r->anova->method == AnovaMethod::kWelch);
  CHECK(r->posthoc->method == PosthocMethod::kGamesHowell);
}

TEST_CASE("binning: rebin input and option errors", "[binning]") {
  std::vector<FaceMean> faces = {{"a", 1.0}, {"b", 2.0}, {"a", 3.0}};
  CHECK(Rebin(faces).error().field() == "faces[2].id");
  faces[2] = {"", 3.0};
  CHECK(Rebin(faces).error().field() == "faces[2].id");
  faces[2] = {"c", std::nan("")};
  CHECK(Rebin(faces).error().field() == "faces[2].mean");
  faces[2] = {"c", 3.0};
  RebinOptions opt;
  opt.k_max = 1;
  CHECK(Rebin(faces, opt).error().field() == "k_max");
  opt = {};
  opt.alpha = 1.5;
  CHECK(Rebin(faces, opt).error().field() == "alpha");
  opt = {};
  opt.labels[3] = {"x", "y"};
  CHECK(Rebin(faces, opt).error().field() == "labels[3]");
  opt.labels[3] = {"x", "x", "y"};
  CHECK(Rebin(faces, opt).error().field() == "labels[3]");
}

TEST_CASE("binning: perfect separation publishes F = inf under both decisions", "[binning]") {
  // 3 levels x 8 faces, every face of a level at exactly the same mean (issue 19): zero
  // within-bin spread. The responses behind each mean do vary (n = 20, sd = 1), so the
  // selection-aware test has a noise model and must still choose k = 3.
  std::vector<FaceMean> faces;
  for (int level = 0; level < 3; ++level) {
    for (int i = 0; i < 8; ++i) {
      faces.push_back(
          {"f" + std::to_string(level) + std::to_string(i), 2.0 + 2.0 * level, 20, 1.0});
    }
  }
  for (KDecision decision : {KDecision::kSelectionAware, KDecision::kClassic}) {
    RebinOptions opt;
    opt.selection.decision = decision;
    auto r = Rebin(faces, opt);
    REQUIRE(r.has_value());
    CHECK(r->decided_by == decision);
    CHECK(r->k == 3);  // k = 4: only 3 distinct means
    REQUIRE(r->anova.has_value());
    CHECK(std::isinf(r->anova->f));
    CHECK(r->anova->p == 0.0);
    CHECK(r->anova->ss_within == 0.0);
    // SS_between = 8 * (4 + 0 + 4) = 64, exactly.
    CHECK(r->anova->ss_between == Approx(64.0).epsilon(1e-12));
    REQUIRE(r->pairs.size() == 3);
    for (const BinPair& p : r->pairs) {
      CHECK(std::isinf(p.comparison.q));
      CHECK(p.comparison.p_adj == 0.0);
      CHECK(p.comparison.significant);
    }
    if (decision == KDecision::kSelectionAware) {
      // The separation statistics use the known se, so they stay finite: the observed
      // survey beats all 999 null draws, p = 1 / 1000.
      REQUIRE(r->selection.has_value());
      CHECK(std::isfinite(r->selection->anova.observed));
      CHECK(r->selection->anova.p == Approx(1.0 / 1000.0));
      for (const BinPair& p : r->pairs) {
        if (p.p_selection) CHECK(*p.p_selection == Approx(1.0 / 1000.0));
      }
    }
  }
}

}  // namespace
}  // namespace smiled
