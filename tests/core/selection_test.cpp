// Tests of smiled/selection_test.h and the selection-aware choice of k in Rebin (issue 19):
// the NumPy oracle on pre-drawn null samples, determinism of the seeded path, and the
// simulation proof (noise surveys, two-cluster surveys).
#include "smiled/selection_test.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "smiled/binning.h"
#include "smiled/random.h"

namespace smiled {
namespace {

nlohmann::json Golden() {
  std::ifstream in(std::string(SMILED_TEST_DATA_DIR) + "/selection_golden.json");
  REQUIRE(in.good());
  return nlohmann::json::parse(in);
}

bool Close(double a, double b, double rel = 1e-9) {
  return std::abs(a - b) <= rel * std::max(std::abs(a), std::abs(b));
}

// A standard normal for the test's own surveys (Box–Muller; independent of the library's).
double Normal(Rng& rng) {
  const double u = 1.0 - Uniform01(rng);
  const double v = Uniform01(rng);
  return std::sqrt(-2.0 * std::log(u)) * std::cos(6.283185307179586 * v);
}

// A survey: face f has true mean truth[f] and 8..12 ratings round(truth + sd z) on 1..7.
std::vector<FaceMean> Survey(const std::vector<double>& truth, double sd, Rng& rng) {
  std::vector<FaceMean> faces;
  for (std::size_t f = 0; f < truth.size(); ++f) {
    const auto n = static_cast<std::int64_t>(8 + UniformIndex(rng, 5));
    std::vector<double> r;
    for (std::int64_t i = 0; i < n; ++i) {
      r.push_back(std::clamp(std::round(truth[f] + sd * Normal(rng)), 1.0, 7.0));
    }
    double mean = 0.0;
    for (double x : r) mean += x;
    mean /= static_cast<double>(n);
    double m2 = 0.0;
    for (double x : r) m2 += (x - mean) * (x - mean);
    std::string id = "f";
    id += std::to_string(f);
    faces.push_back({id, mean, n, std::sqrt(m2 / static_cast<double>(n - 1))});
  }
  return faces;
}

TEST_CASE("selection: matches the NumPy oracle on its pre-drawn null samples", "[selection]") {
  const auto golden = Golden();
  for (const auto& c : golden.at("cases")) {
    INFO("case " << c.at("name").get<std::string>());
    const auto means = c.at("sorted_means").get<std::vector<double>>();
    const auto se = c.at("se").get<std::vector<double>>();
    const auto begin = c.at("begin").get<std::vector<std::size_t>>();
    const auto k = c.at("k").get<std::int64_t>();
    // The observed partition is the library's optimal partition too.
    auto part = OptimalPartition(means, k);
    REQUIRE(part);
    CHECK(part->begin == begin);
    auto centres = NullCentres(means, k - 1);
    REQUIRE(centres);
    const auto want_centres = c.at("null_centres").get<std::vector<double>>();
    for (std::size_t i = 0; i < means.size(); ++i) CHECK(Close((*centres)[i], want_centres[i]));

    const auto anova_samples = c.at("anova_samples").get<std::vector<std::vector<double>>>();
    const auto adjacent_samples = c.at("adjacent_samples").get<std::vector<std::vector<double>>>();
    auto r = SelectionTestWithSamples({means, se, begin}, anova_samples, adjacent_samples);
    REQUIRE(r);
    CHECK(r->k == k);
    CHECK(Close(r->anova.observed, c.at("f_se").get<double>()));
    const auto anova_null = c.at("anova_null").get<std::vector<double>>();
    const auto adjacent_null = c.at("adjacent_null").get<std::vector<double>>();
    REQUIRE(r->anova_null.size() == anova_null.size());
    REQUIRE(r->adjacent_null.size() == adjacent_null.size());
    for (std::size_t b = 0; b < anova_null.size(); ++b) {
      INFO("draw " << b);
      CHECK(Close(r->anova_null[b], anova_null[b]));
      CHECK(Close(r->adjacent_null[b], adjacent_null[b]));
    }
    CHECK(r->anova.exceed == c.at("anova_exceed").get<std::int64_t>());
    CHECK(r->anova.p == c.at("anova_p").get<double>());
    const auto& pairs = c.at("adjacent");
    REQUIRE(r->adjacent.size() == pairs.size());
    for (std::size_t i = 0; i < pairs.size(); ++i) {
      CHECK(Close(r->adjacent[i].observed, pairs[i].at("z2").get<double>()));
      CHECK(r->adjacent[i].exceed == pairs[i].at("exceed").get<std::int64_t>());
      CHECK(r->adjacent[i].p == pairs[i].at("p").get<double>());
    }
  }
}

TEST_CASE("selection: the seeded path is deterministic and seed-dependent", "[selection]") {
  Rng rng = MakeRng(5);
  std::vector<double> truth(40, 3.0);
  for (std::size_t i = 20; i < truth.size(); ++i) truth[i] = 4.2;
  auto faces = Survey(truth, 1.5, rng);
  std::vector<double> means, se;
  for (const auto& f : faces) means.push_back(f.mean);
  std::sort(means.begin(), means.end());
  for (std::size_t i = 0; i < means.size(); ++i)
    se.push_back(0.45 + 0.001 * static_cast<double>(i));
  auto part = OptimalPartition(means, 3);
  REQUIRE(part);
  const ObservedBins obs{means, se, part->begin};
  SelectionTestOptions o;
  o.draws = 199;
  auto a = SelectionTest(obs, o);
  auto b = SelectionTest(obs, o);
  REQUIRE(a);
  REQUIRE(b);
  CHECK(a->anova_null == b->anova_null);
  CHECK(a->adjacent_null == b->adjacent_null);
  CHECK(a->anova.p == b->anova.p);
  REQUIRE(a->adjacent.size() == 2);
  CHECK(a->adjacent[1].p == b->adjacent[1].p);
  // The p-values are what the simulated statistics say.
  std::int64_t exceed = 0;
  for (double f : a->anova_null) exceed += f >= a->anova.observed ? 1 : 0;
  CHECK(a->anova.exceed == exceed);
  CHECK(a->anova.p == static_cast<double>(1 + exceed) / 200.0);
  // The ANOVA side equals AnovaSelectionTests' (the same draws), and the adjacent side
  // AdjacentSelectionTests'.
  auto sep2 = OptimalPartition(means, 2);
  auto f2 = SeparationOf(means, se, sep2->begin);
  auto f3 = SeparationOf(means, se, part->begin);
  auto all = AnovaSelectionTests(se, std::vector<double>{f2->f_se, f3->f_se}, 3, o);
  REQUIRE(all);
  CHECK(all->at(1).exceed == a->anova.exceed);
  auto adj = AdjacentSelectionTests(obs, o);
  REQUIRE(adj);
  CHECK(adj->null == a->adjacent_null);
  // Another seed draws other samples.
  o.seed = 20;
  auto c = SelectionTest(obs, o);
  REQUIRE(c);
  CHECK(c->anova_null != a->anova_null);
  CHECK(c->adjacent_null != a->adjacent_null);
}

// AnovaSelectionTests skips the partition of a draw whose F_se is provably below every
// observed value. Oracle: the full null of the same draws (SelectionTest's anova_null, one
// F_se per draw), counted by brute force, at thresholds inside the null's range (draws
// decided both ways), just above it, and up to where the bound (about 2 SS / (q - 1) /
// mean se^2) lets some draws and not others skip.
TEST_CASE("selection: the ANOVA's early exit changes no count", "[selection]") {
  Rng rng = MakeRng(11);
  auto faces = Survey(std::vector<double>(300, 4.0), 1.5, rng);
  std::vector<double> means, se;
  for (const auto& f : faces) means.push_back(f.mean);
  std::sort(means.begin(), means.end());
  for (std::size_t i = 0; i < means.size(); ++i) {
    se.push_back(0.3 + 0.002 * static_cast<double>(i % 50));
  }
  SelectionTestOptions o;
  o.draws = 199;
  for (std::int64_t k = 2; k <= 4; ++k) {
    INFO("k_max " << k);
    auto part = OptimalPartition(means, k);
    REQUIRE(part);
    auto full = SelectionTest({means, se, part->begin}, o);
    REQUIRE(full);
    std::vector<double> sorted_null = full->anova_null;
    std::sort(sorted_null.begin(), sorted_null.end());
    const double top = sorted_null.back();
    std::vector<double> thresholds = {sorted_null.front(), sorted_null[100], top,
                                      std::nextafter(top, 1e300)};
    for (double factor = 1.25; factor <= 6.0; factor += 0.25) thresholds.push_back(factor * top);
    for (double t : thresholds) {
      INFO("threshold " << t);
      // Every smaller q at the same threshold: the exit needs all of them below.
      std::vector<double> observed(static_cast<std::size_t>(k - 1), t);
      auto fast = AnovaSelectionTests(se, observed, k, o);
      REQUIRE(fast);
      std::int64_t exceed = 0;
      for (double f : full->anova_null) exceed += f >= t ? 1 : 0;
      CHECK(fast->back().exceed == exceed);
      CHECK(fast->back().p == static_cast<double>(1 + exceed) / 200.0);
    }
  }
}

// The optimal k-partition of a sample by the O(k n^2) recurrence over every start, with each
// segment's within SS summed two-pass (no prefix sums), ties to the smallest start.
std::vector<std::size_t> BruteForcePartition(const std::vector<double>& x, std::size_t k) {
  const std::size_t n = x.size();
  std::vector<std::vector<double>> ss(n, std::vector<double>(n, 0.0));
  for (std::size_t j = 0; j < n; ++j) {
    for (std::size_t i = j; i < n; ++i) {
      double mean = 0.0;
      for (std::size_t t = j; t <= i; ++t) mean += x[t];
      mean /= static_cast<double>(i - j + 1);
      for (std::size_t t = j; t <= i; ++t) ss[j][i] += (x[t] - mean) * (x[t] - mean);
    }
  }
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<std::vector<double>> d(k, std::vector<double>(n, inf));
  std::vector<std::vector<std::size_t>> arg(k, std::vector<std::size_t>(n, 0));
  for (std::size_t i = 0; i < n; ++i) d[0][i] = ss[0][i];
  for (std::size_t q = 1; q < k; ++q) {
    for (std::size_t i = q; i < n; ++i) {
      for (std::size_t j = q; j <= i; ++j) {
        const double c = d[q - 1][j - 1] + ss[j][i];
        if (c < d[q][i]) {
          d[q][i] = c;
          arg[q][i] = j;
        }
      }
    }
  }
  std::vector<std::size_t> begin(k + 1, 0);
  begin[k] = n;
  for (std::size_t q = k - 1, i = n - 1; q >= 1; --q) {
    begin[q] = arg[q][i];
    i = begin[q] - 1;
  }
  return begin;
}

// The per-draw partition stops its scans early (PartitionWorkspace::Scan). Oracle: the brute
// force above on the same samples, with and without ties, on clustered and on flat data (wide
// scan ranges) and within 1e-8 of one value (RadixSorter's fallback), through the statistics
// the partition feeds.
TEST_CASE("selection: the null partition equals the brute-force optimum", "[selection]") {
  Rng rng = MakeRng(19);
  int compared = 0;
  for (int trial = 0; trial < 240; ++trial) {
    const auto k = static_cast<std::size_t>(2 + trial % 5);
    const std::size_t n = k + UniformIndex(rng, trial % 8 == 0 ? 150 : 40);
    const bool ties = trial % 3 == 0;
    const double spread = trial % 2 == 0 ? 4.0 : 0.0;  // clustered or flat
    const bool narrow = trial % 7 == 3;
    std::vector<double> sample(n), se(n);
    for (std::size_t i = 0; i < n; ++i) {
      double v = spread * static_cast<double>(UniformIndex(rng, k)) + Normal(rng);
      if (ties) v = std::round(v * 2.0) / 2.0;
      if (narrow) v = 4.0 + 1e-9 * v;  // one high half of the keys: the sort's full passes
      sample[i] = v;
      se[i] = 0.5 + Uniform01(rng);
    }
    INFO("trial " << trial << ", n " << n << ", k " << k << (ties ? ", ties" : ""));
    auto got = NullStatisticsOf(std::vector<std::vector<double>>{sample}, se, k);
    REQUIRE(got);
    // Sorted by (value, position), as the sample's evaluation orders it.
    std::vector<std::size_t> order(n);
    for (std::size_t i = 0; i < n; ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(),
                     [&](std::size_t a, std::size_t b) { return sample[a] < sample[b]; });
    std::vector<double> x(n), sx(n);
    for (std::size_t i = 0; i < n; ++i) {
      x[i] = sample[order[i]];
      sx[i] = se[order[i]];
    }
    const std::vector<std::size_t> begin = BruteForcePartition(x, k);
    auto want = SeparationOf(x, sx, begin);
    REQUIRE(want);
    CHECK(Close(got->f_se[0], want->f_se, 1e-7));
    if (!ties) {  // with ties several partitions can share the optimum
      CHECK(Close(got->min_adjacent[0], want->min_adjacent, 1e-7));
      ++compared;
    }
  }
  CHECK(compared >= 150);
}

TEST_CASE("selection: errors name the field", "[selection]") {
  const std::vector<double> means = {1.0, 2.0, 3.0, 4.0};
  std::vector<double> se = {0.1, 0.1, 0.1, 0.1};
  const std::vector<std::size_t> begin = {0, 2, 4};
  SelectionTestOptions o;
  o.draws = 0;
  CHECK(SelectionTest({means, se, begin}, o).error().field() == "draws");
  se[2] = 0.0;
  CHECK(SelectionTest({means, se, begin}).error().field() == "se[2]");
  se[2] = 0.1;
  const std::vector<std::size_t> bad = {0, 4};
  CHECK(SelectionTest({means, se, bad}).error().field() == "begin");
  const std::vector<std::vector<double>> short_sample = {{1.0, 2.0}};
  CHECK(SelectionTestWithSamples({means, se, begin}, short_sample, short_sample).error().field() ==
        "samples[0]");
  RebinOptions ro;
  ro.selection.test.draws = 0;
  CHECK(ro.Validate().field() == "selection.draws");
  // (99 + 1) * 0.001 < 1: no p can pass, and the rejection says so.
  ro.selection.test.draws = 99;
  Rng rng = MakeRng(3);
  std::vector<double> truth(20, 2.0);
  truth.insert(truth.end(), 20, 6.0);
  auto few = Rebin(Survey(truth, 1.0, rng), ro);
  REQUIRE(few);
  CHECK(few->k == 0);
  CHECK_THAT(few->reason, Catch::Contains("raise selection draws"));
  std::vector<FaceMean> faces = {{"a", 1.0, 3, 0.5}, {"b", 2.0, -1, 0.5}};
  CHECK(Rebin(faces).error().field() == "faces[1].n");
  faces[1] = {"b", 2.0, 3, -0.5};
  CHECK(Rebin(faces).error().field() == "faces[1].sd");
}

// The sequential adjacent test (SelectionTestOptions::stop_after, Besag & Clifford 1991).
// Oracle: the fixed-B test of the same stream. The stopped test's null is the fixed one's
// first L values, L is where the fixed null reaches its h-th value >= the weakest pair's z^2
// (found here by brute force), the p of a pair with h exceedances there is h / L and the
// others' are their plain rank over those L draws. A test whose data pass never stops and equals
// the fixed one.
TEST_CASE("selection: a sequential adjacent test stops at the h-th exceedance", "[selection]") {
  Rng rng = MakeRng(23);
  std::vector<double> noise_means, noise_se;
  for (const auto& f : Survey(std::vector<double>(60, 4.0), 1.5, rng)) {
    noise_means.push_back(f.mean);
  }
  std::sort(noise_means.begin(), noise_means.end());
  for (std::size_t i = 0; i < noise_means.size(); ++i) {
    noise_se.push_back(0.4 + 0.002 * static_cast<double>(i));
  }
  for (std::int64_t k : {2, 3, 4}) {
    auto part = OptimalPartition(noise_means, k);
    REQUIRE(part);
    const ObservedBins obs{noise_means, noise_se, part->begin};
    SelectionTestOptions fixed;
    fixed.draws = 299;
    auto all = AdjacentSelectionTests(obs, fixed);
    REQUIRE(all);
    REQUIRE(all->null.size() == 299);
    double weakest = all->pairs.front().observed;
    for (const MonteCarloP& p : all->pairs) weakest = std::min(weakest, p.observed);
    for (std::int64_t h : {1, 3, 10}) {
      CAPTURE(k, h);
      SelectionTestOptions seq = fixed;
      seq.stop_after = h;
      auto s = AdjacentSelectionTests(obs, seq);
      REQUIRE(s);
      std::size_t l = 0;
      for (std::int64_t hits = 0; l < all->null.size() && hits < h; ++l) {
        hits += all->null[l] >= weakest ? 1 : 0;
      }
      std::int64_t reached = 0;
      for (std::size_t b = 0; b < l; ++b) reached += all->null[b] >= weakest ? 1 : 0;
      REQUIRE(reached == h);  // noise: every k's weakest pair is exceeded often
      REQUIRE(s->null.size() == l);
      CHECK(std::equal(s->null.begin(), s->null.end(), all->null.begin()));
      REQUIRE(s->pairs.size() == all->pairs.size());
      for (const MonteCarloP& p : s->pairs) {
        std::int64_t exceed = 0;
        for (std::size_t b = 0; b < l; ++b) exceed += all->null[b] >= p.observed ? 1 : 0;
        CHECK(p.exceed == exceed);
        CHECK(p.draws == static_cast<std::int64_t>(l));
        // The pairs whose count reached h at L (the weakest, and any other that no draw
        // separates from it) have the sequential p; the others their rank over L draws.
        CHECK(p.stopped == (exceed == h));
        if (p.observed == weakest) CHECK(p.stopped);
        const double expect = exceed == h
                                  ? static_cast<double>(h) / static_cast<double>(l)
                                  : static_cast<double>(1 + exceed) / static_cast<double>(1 + l);
        CHECK(p.p == expect);
        CHECK(p.p > 0.001);  // a stopped test never rejects at alpha <= h / B
      }
    }
  }
  // Well separated: no simulated survey reaches the weakest pair, the test runs all B.
  std::vector<double> truth(20, 2.0);
  truth.insert(truth.end(), 20, 6.0);
  std::vector<double> means, se;
  for (const auto& f : Survey(truth, 1.0, rng)) means.push_back(f.mean);
  std::sort(means.begin(), means.end());
  se.assign(means.size(), 0.3);
  auto part = OptimalPartition(means, 2);
  REQUIRE(part);
  SelectionTestOptions fixed;
  fixed.draws = 199;
  SelectionTestOptions seq = fixed;
  seq.stop_after = 1;
  auto a = AdjacentSelectionTests({means, se, part->begin}, fixed);
  auto b = AdjacentSelectionTests({means, se, part->begin}, seq);
  REQUIRE(a);
  REQUIRE(b);
  CHECK(a->null == b->null);
  REQUIRE(b->pairs.size() == 1);
  CHECK(b->pairs[0].p == a->pairs[0].p);
  CHECK(b->pairs[0].p == 1.0 / 200.0);
  CHECK_FALSE(b->pairs[0].stopped);
  seq.stop_after = 200;
  CHECK(seq.Validate().field() == "stop_after");
  seq.stop_after = -1;
  CHECK(seq.Validate().field() == "stop_after");
}

// Rebin's default (sequential adjacent tests) chooses the k of the fixed-B tests on every
// survey, with the same p-values for that k, and says how far each rejected k's test ran.
TEST_CASE("selection: the sequential tests choose the k of all B draws", "[selection]") {
  Rng rng = MakeRng(29);
  RebinOptions fixed;
  fixed.selection.test.stop_after = 0;
  int stopped = 0;
  for (int s = 0; s < 16; ++s) {
    std::vector<double> truth;
    const int levels = 1 + s % 4;
    for (int c = 0; c < levels; ++c) truth.insert(truth.end(), 64 / levels, 2.0 + 1.2 * c);
    const auto faces = Survey(truth, 1.5, rng);
    auto a = Rebin(faces, fixed);
    auto b = Rebin(faces);
    REQUIRE(a);
    REQUIRE(b);
    CAPTURE(s, a->reason);
    CHECK(b->k == a->k);
    CHECK(b->stop_after == 1);
    CHECK(a->stop_after == 0);
    if (a->selection) {
      REQUIRE(b->selection);
      CHECK(b->selection->anova.p == a->selection->anova.p);
      REQUIRE(b->selection->adjacent.size() == a->selection->adjacent.size());
      for (std::size_t i = 0; i < a->selection->adjacent.size(); ++i) {
        CHECK(b->selection->adjacent[i].p == a->selection->adjacent[i].p);
      }
    }
    REQUIRE(b->rejected.size() == a->rejected.size());
    for (std::size_t i = 0; i < b->rejected.size(); ++i) {
      CHECK(b->rejected[i].cause == a->rejected[i].cause);
      if (a->rejected[i].adjacent_p_selection.empty()) continue;
      CHECK(a->rejected[i].adjacent_draws == 999);
      CHECK(b->rejected[i].adjacent_draws <= 999);
      if (b->rejected[i].adjacent_draws < 999) {
        ++stopped;
        CHECK_THAT(b->rejected[i].message, Catch::Contains("sequential test: stopped"));
        // The detail names the deciding pair(s) only: those at h exceedances, whose p = h / L
        // is the largest (every other pair has fewer exceedances, p <= h / (1 + L)).
        const auto& ps = b->rejected[i].adjacent_p_selection;
        const double top = *std::max_element(ps.begin(), ps.end());
        const auto deciding = std::count(ps.begin(), ps.end(), top);
        std::size_t named = 0;
        for (std::size_t at = b->rejected[i].message.find(" vs "); at != std::string::npos;
             at = b->rejected[i].message.find(" vs ", at + 1)) {
          ++named;
        }
        CHECK(named == static_cast<std::size_t>(deciding));
      }
    }
  }
  CHECK(stopped > 0);
}

TEST_CASE("selection: what decides k, and both p-values are reported", "[selection]") {
  Rng rng = MakeRng(7);
  std::vector<double> truth;
  for (int c = 0; c < 3; ++c) truth.insert(truth.end(), 16, 2.0 + 2.0 * c);
  const auto faces = Survey(truth, 1.2, rng);
  auto r = Rebin(faces);
  REQUIRE(r);
  CHECK(r->decided_by == KDecision::kSelectionAware);
  CHECK(r->k == 3);
  CHECK(r->draws == 999);
  CHECK(r->seed == 19);
  REQUIRE(r->selection);
  CHECK(r->selection->anova.p == 1.0 / 1000.0);
  REQUIRE(r->selection->adjacent.size() == 2);
  int adjacent = 0;
  for (const BinPair& p : r->pairs) {
    CHECK(p.p_selection.has_value() == (p.comparison.b == p.comparison.a + 1));
    if (p.p_selection) ++adjacent;
  }
  CHECK(adjacent == 2);
  // k = 4 was rejected by the selection-aware adjacent test although the classic ANOVA says
  // p < alpha; both p-values are in the rejection.
  REQUIRE(r->rejected.size() == 1);
  const KRejection& four = r->rejected[0];
  CHECK(four.k == 4);
  CHECK(four.cause == RejectionCause::kSelectionAdjacentNotSignificant);
  REQUIRE(four.anova_p);
  CHECK(*four.anova_p < 1e-10);
  CHECK(four.anova_p_selection == 1.0 / 1000.0);
  CHECK(four.adjacent_p_selection.size() == 3);
  CHECK_THAT(four.message, Catch::Contains("p_selection=") && Catch::Contains("classic p_adj="));

  // The classic decision: the report's rule, no simulation.
  RebinOptions classic;
  classic.selection.decision = KDecision::kClassic;
  auto c = Rebin(faces, classic);
  REQUIRE(c);
  CHECK(c->decided_by == KDecision::kClassic);
  CHECK(c->draws == 0);
  CHECK_FALSE(c->selection);
  for (const BinPair& p : c->pairs) CHECK_FALSE(p.p_selection);

  // Faces without response counts: the classic decision, and the note says why.
  std::vector<FaceMean> bare;
  for (const auto& f : faces) bare.push_back({f.id, f.mean});
  auto b = Rebin(bare);
  REQUIRE(b);
  CHECK(b->decided_by == KDecision::kClassic);
  CHECK_THAT(b->selection_note, Catch::Contains("no response count"));

  // A face with one response takes the pooled sd; own-sd noise works too.
  auto one = faces;
  one[0].n = 1;
  one[0].sd = std::nan("");
  RebinOptions own;
  own.selection.noise = NoiseModel::kOwnSd;
  auto o = Rebin(one, own);
  REQUIRE(o);
  CHECK(o->decided_by == KDecision::kSelectionAware);
  CHECK(o->k == 3);
}

// The proof of issue 19 §1: the rates over seeded surveys.
TEST_CASE("selection: noise surveys rarely get k > 1, two clusters get k = 2", "[selection]") {
  const auto start = std::chrono::steady_clock::now();
  Rng rng = MakeRng(1919);
  int noise_k = 0, classic_noise_k = 0;
  const int noise_surveys = 200;
  RebinOptions classic;
  classic.selection.decision = KDecision::kClassic;
  for (int s = 0; s < noise_surveys; ++s) {
    const auto faces = Survey(std::vector<double>(64, 4.0), 1.5, rng);
    auto r = Rebin(faces);
    REQUIRE(r);
    noise_k += r->k > 1 ? 1 : 0;
    if (s < 20) {
      auto c = Rebin(faces, classic);
      REQUIRE(c);
      classic_noise_k += c->k > 1 ? 1 : 0;
    }
  }
  int two_k2 = 0;
  const int two_surveys = 100;
  std::vector<double> truth(32, 3.0);
  truth.insert(truth.end(), 32, 5.0);
  for (int s = 0; s < two_surveys; ++s) {
    auto r = Rebin(Survey(truth, 1.5, rng));
    REQUIRE(r);
    two_k2 += r->k == 2 ? 1 : 0;
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double noise_rate = static_cast<double>(noise_k) / noise_surveys;
  const double two_rate = static_cast<double>(two_k2) / two_surveys;
  std::printf(
      "issue 19 simulation (64 faces, 8-12 ratings, sd 1.5, B = 999, alpha = 0.001):\n"
      "  noise surveys (true mean 4): k > 1 in %d / %d = %.1f %% (classic rule: %d / 20)\n"
      "  two-cluster surveys (3 vs 5): k = 2 in %d / %d = %.1f %%\n"
      "  %.1f s\n",
      noise_k, noise_surveys, 100.0 * noise_rate, classic_noise_k, two_k2, two_surveys,
      100.0 * two_rate, seconds);
  CHECK(noise_rate <= 0.02);
  CHECK(two_rate >= 0.95);
  CHECK(classic_noise_k >= 15);  // the defect this fixes: the classic rule says k > 1
}

}  // namespace
}  // namespace smiled
