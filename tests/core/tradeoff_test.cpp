// Tests of smiled/tradeoff.h: hold-one-out precision and sampled variety over m (the
// report's §6.2; DESIGN §4).
#include <catch2/catch.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

#include "smiled/tradeoff.h"
#include "survey_fixture.h"
#include "sweep_fixture.h"

using namespace smiled;
using smiled::test::Sweep;

namespace {

// The trade-off by definition (tradeoff.h), with nothing reused: for every m and fold,
// Train on data.WithoutFace(f), predict the held-out face, and test every point of the
// variety grid with the fold classifier; the variance of the points inside is computed
// directly (two passes in long double over their double coordinates). The oracle of the
// incremental computation.
std::vector<TradeoffPoint> BruteForceCurve(const PvlData& data, int level, const TradeoffOptions& o,
                                           double r) {
  const Eigen::MatrixXd grid = *TradeoffVarietyGrid(data, o);
  std::vector<TradeoffPoint> out;
  for (int m = o.m_min; m <= o.m_max; ++m) {
    TradeoffPoint pt;
    pt.m = m;
    double variety_sum = 0.0;
    for (int f = 0; f < data.size(); ++f) {
      PvlOptions po = o.pvl;
      po.m = m;
      po.r = r;
      const PvlClassifier clf = *PvlClassifier::Train(data.WithoutFace(f), level, po);
      if (clf.Predict(data.scaled_point(f))) {
        ++pt.predicted_positive;
        pt.true_positive += data.label(f) == level ? 1 : 0;
      }
      std::vector<Eigen::Index> in;
      for (Eigen::Index p = 0; p < grid.rows(); ++p) {
        const Eigen::VectorXd x = grid.row(p).transpose();
        if (clf.Predict(x)) in.push_back(p);
      }
      if (in.empty()) {
        ++pt.empty_folds;
        continue;
      }
      if (in.size() < 2) continue;
      long double mean_var = 0.0L;
      for (int k = 0; k < data.dim(); ++k) {
        long double mu = 0.0L, ss = 0.0L;
        for (Eigen::Index p : in) mu += grid(p, k);
        mu /= static_cast<long double>(in.size());
        for (Eigen::Index p : in) ss += (grid(p, k) - mu) * (grid(p, k) - mu);
        mean_var += ss / static_cast<long double>(in.size() - 1);
      }
      variety_sum += static_cast<double>(mean_var / data.dim());
      ++pt.variety_folds;
    }
    pt.precision = pt.predicted_positive == 0
                       ? std::numeric_limits<double>::quiet_NaN()
                       : static_cast<double>(pt.true_positive) / pt.predicted_positive;
    pt.variety = pt.variety_folds == 0 ? std::numeric_limits<double>::quiet_NaN()
                                       : variety_sum / pt.variety_folds;
    out.push_back(pt);
  }
  return out;
}

// Options for the structural tests: a 2^12-point variety grid keeps them fast.
TradeoffOptions CoarseOptions(int m_min, int m_max, std::uint64_t seed) {
  TradeoffOptions o;
  o.m_min = m_min;
  o.m_max = m_max;
  o.seed = seed;
  o.variety_grid_bits = 12;
  return o;
}

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

// Precision exactly; variety to 1e-9 relative: the curve's is exact on the grid's dyadic
// coordinates, the oracle's sums the doubles they round to (errors of about 1e-16 of a
// coordinate, amplified by at most 1 / variance <= 1e4).
void CheckAgainstBruteForce(const PvlData& data, int level, const TradeoffOptions& o) {
  const TradeoffResult res = *ComputeTradeoff(data, level, o);
  const std::vector<TradeoffPoint> want = BruteForceCurve(data, level, o, res.params.r);
  REQUIRE(res.curve.size() == want.size());
  for (std::size_t i = 0; i < want.size(); ++i) {
    const TradeoffPoint& a = res.curve[i];
    const TradeoffPoint& b = want[i];
    INFO("faces " << data.size() << " level " << level << " m " << b.m);
    CHECK(a.m == b.m);
    CHECK(a.predicted_positive == b.predicted_positive);
    CHECK(a.true_positive == b.true_positive);
    CHECK(SameBits(a.precision, b.precision));
    CHECK(a.empty_folds == b.empty_folds);
    CHECK(a.variety_folds == b.variety_folds);
    if (std::isnan(b.variety)) {
      CHECK(std::isnan(a.variety));
    } else {
      CHECK(a.variety == Approx(b.variety).epsilon(1e-9));
    }
  }
}

}  // namespace

TEST_CASE("tradeoff: the curve of training every fold from scratch", "[tradeoff]") {
  const PvlData sweep = *PvlData::Create(Sweep());
  TradeoffOptions o;
  o.seed = 3;
  o.variety_grid_bits = 9;  // 8^3 points: every fold's region is tested point by point
  for (int level : {0, 3}) {
    o.m_min = 13;
    o.m_max = 17;  // past the 16 positives: the saturated folds too
    CheckAgainstBruteForce(sweep, level, o);
  }
  // A random survey: margins of every kind, positives whose nearest negative is held out,
  // and coincident faces (ties in margins and in the rank order, by id; a duplicate
  // negative, so the second-nearest distance equals the nearest).
  PvlDataset ds = test::RandomSurvey(32, 1);
  ds.features.row(5) = ds.features.row(6);
  ds.features.row(7) = ds.features.row(6);
  const PvlData data = *PvlData::Create(ds);
  o.variety_grid_bits = 12;
  for (int level : {0, 2}) {
    o.m_min = 1;
    o.m_max = 9;
    CheckAgainstBruteForce(data, level, o);
  }
  // An explicit r and another n and t, and a grid that does not split evenly (10 bits:
  // 3 per axis).
  o.pvl.r = 0.3;
  o.pvl.n = 3;
  o.pvl.t = 0.5;
  o.m_min = 1;
  o.m_max = 4;
  o.variety_grid_bits = 10;
  CheckAgainstBruteForce(sweep, 2, o);
  // The corner set (issue 19): every vote fraction 0.25 < t, no fold has a region.
  const PvlData corners = *PvlData::Create(test::CornerSurvey());
  o = {};
  o.m_min = 1;
  o.m_max = 8;
  o.variety_grid_bits = 9;
  CheckAgainstBruteForce(corners, 3, o);
}

TEST_CASE("tradeoff: the grid's variety is the variance the exact sampler estimates",
          "[tradeoff]") {
  // The quantity is the variance of the uniform distribution on each fold model's region.
  // Independent estimate: per fold, 4,000 points of SampleExact on the fold's own cover
  // (rebuilt by Train on data.WithoutFace(f)); the sample variance of a uniform-like
  // distribution has a relative standard error of about sqrt(0.8 / 4000) = 1.4 % per
  // feature and fold, so the mean over 64 folds and 3 features is within about 0.2 %. The
  // 2^18-point stratified grid errs far less. 2 % is ten standard errors.
  const PvlData data = *PvlData::Create(Sweep());
  TradeoffOptions o;
  o.m_min = o.m_max = 8;
  o.seed = 2;
  const TradeoffResult res = *ComputeTradeoff(data, 3, o);
  REQUIRE(res.curve.size() == 1);
  double sum = 0.0;
  int folds = 0, empty = 0;
  for (int f = 0; f < data.size(); ++f) {
    PvlOptions po;
    po.m = 8;
    po.r = res.params.r;
    const PvlClassifier clf = *PvlClassifier::Train(data.WithoutFace(f), 3, po);
    const PvlCover cover = *PvlCover::Build(clf);
    if (cover.stats().empty) {
      ++empty;
      continue;
    }
    SampleOptions so;
    so.count = 4000;
    so.seed = 17;
    so.stream = static_cast<std::uint64_t>(f);
    const SampleResult s = *SampleExact(cover, so);
    REQUIRE(s.scaled.rows() == 4000);
    double v = 0.0;
    for (int k = 0; k < data.dim(); ++k) {
      const double mu = s.scaled.col(k).mean();
      v += (s.scaled.col(k).array() - mu).square().sum() / 3999.0;
    }
    sum += v / data.dim();
    ++folds;
  }
  const TradeoffPoint& pt = res.curve.front();
  INFO("grid variety " << pt.variety << " sampled " << sum / folds << " folds " << folds);
  REQUIRE(folds > 0);
  CHECK(pt.variety_folds == folds);
  CHECK(pt.empty_folds == empty);
  CHECK(pt.variety == Approx(sum / folds).epsilon(0.02));
}

TEST_CASE("tradeoff: balls found again on every visit give the stored balls' curve", "[tradeoff]") {
  // stored_ball_points = 0: no list fits, every ball is enumerated from the grid each time.
  const PvlData data = *PvlData::Create(test::RandomSurvey(40, 2));
  TradeoffOptions o = CoarseOptions(1, 12, 6);
  const TradeoffResult stored = *ComputeTradeoff(data, 1, o);
  o.stored_ball_points = 0;
  const TradeoffResult found = *ComputeTradeoff(data, 1, o);
  REQUIRE(stored.curve.size() == found.curve.size());
  int defined = 0;
  for (std::size_t i = 0; i < stored.curve.size(); ++i) {
    INFO("m " << stored.curve[i].m);
    CHECK(stored.curve[i].variety_folds == found.curve[i].variety_folds);
    CHECK(stored.curve[i].empty_folds == found.curve[i].empty_folds);
    CHECK(SameBits(stored.curve[i].variety, found.curve[i].variety));
    defined += std::isnan(stored.curve[i].variety) ? 0 : 1;
  }
  CHECK(defined > 0);
}

TEST_CASE("tradeoff: a set cancel flag stops the computation", "[tradeoff]") {
  const PvlData data = *PvlData::Create(Sweep());
  TradeoffOptions o;
  std::atomic<bool> cancel{true};
  int asked = 0;
  o.cancelled = [&] {
    ++asked;
    return cancel.load();
  };
  const auto res = ComputeTradeoff(data, 3, o);
  REQUIRE_FALSE(res.has_value());
  CHECK(res.error().code() == StatusCode::kUnavailable);
  CHECK(asked == 1);
  cancel = false;
  asked = 0;
  o.variety_grid_bits = 12;
  CHECK(ComputeTradeoff(data, 3, o).has_value());
  CHECK(asked == o.m_max - o.m_min + 1);  // once per m
}

TEST_CASE("tradeoff: hold-one-out precision matches a direct computation", "[tradeoff]") {
  const PvlData data = *PvlData::Create(Sweep());
  const TradeoffOptions o = CoarseOptions(6, 9, 5);
  const TradeoffResult res = *ComputeTradeoff(data, 3, o);
  REQUIRE(res.curve.size() == 4);
  CHECK(res.folds == 64);
  CHECK(res.params.r == Approx(1.05 * std::sqrt(2.0) / 3.0));
  for (const TradeoffPoint& pt : res.curve) {
    // Direct hold-one-out for this m, with the same fixed r.
    int pred = 0, correct = 0;
    for (int f = 0; f < data.size(); ++f) {
      PvlOptions po;
      po.m = pt.m;
      po.r = res.params.r;
      const PvlClassifier c = *PvlClassifier::Train(data.WithoutFace(f), 3, po);
      if (c.Predict(data.scaled_point(f))) {
        ++pred;
        correct += data.label(f) == 3 ? 1 : 0;
      }
    }
    INFO("m " << pt.m);
    CHECK(pt.predicted_positive == pred);
    CHECK(pt.true_positive == correct);
    if (pred == 0) {
      CHECK(std::isnan(pt.precision));
    } else {
      CHECK(pt.precision == static_cast<double>(correct) / pred);
    }
    CHECK(pt.variety_folds + pt.empty_folds <= 64);
    if (pt.variety_folds > 0) {
      CHECK(pt.variety > 0.0);
      CHECK(pt.variety < 1.0 / 12.0 + 1e-9 + 0.05);  // uniform on [0,1] has variance 1/12
    }
  }
  // m = auto: the largest variety among m with precision >= 0.9 (ties: smaller m).
  std::optional<int> want;
  double best = -1.0;
  for (const TradeoffPoint& pt : res.curve) {
    if (pt.precision >= 0.9 && !std::isnan(pt.variety) && pt.variety > best) {
      best = pt.variety;
      want = pt.m;
    }
  }
  CHECK(res.auto_m == want);
  if (!want) CHECK_FALSE(res.message.empty());
}

TEST_CASE("tradeoff: ChooseAutoM re-chooses a curve as a computation with that floor does",
          "[tradeoff]") {
  const PvlData data = *PvlData::Create(Sweep());
  bool some_set = false, some_unset = false;
  for (int level = 0; level < 4; ++level) {
    TradeoffOptions o = CoarseOptions(1, 16, 3);
    const TradeoffResult base = *ComputeTradeoff(data, level, o);
    for (const double floor : {0.0, 0.3, 0.5, 0.7, 0.8, 0.9, 0.95, 1.0}) {
      o.precision_floor = floor;
      const TradeoffResult fresh = *ComputeTradeoff(data, level, o);
      TradeoffResult chosen = base;
      ChooseAutoM(floor, &chosen);
      INFO("level " << level << ", floor " << floor);
      CHECK(chosen.auto_m == fresh.auto_m);
      CHECK(chosen.params.m == fresh.params.m);
      CHECK(chosen.message == fresh.message);
      (fresh.auto_m ? some_set : some_unset) = true;
    }
  }
  CHECK(some_set);  // the levels and floors span both outcomes
  CHECK(some_unset);
}

TEST_CASE("tradeoff: deterministic for a seed", "[tradeoff]") {
  const PvlData data = *PvlData::Create(Sweep());
  TradeoffOptions o = CoarseOptions(8, 9, 11);
  const TradeoffResult a = *ComputeTradeoff(data, 0, o);
  const TradeoffResult b = *ComputeTradeoff(data, 0, o);
  REQUIRE(a.curve.size() == b.curve.size());
  for (size_t i = 0; i < a.curve.size(); ++i) {
    CHECK(std::memcmp(&a.curve[i].variety, &b.curve[i].variety, sizeof(double)) == 0);
    CHECK(a.curve[i].predicted_positive == b.curve[i].predicted_positive);
  }
  CHECK(a.auto_m == b.auto_m);
  o.seed = 12;
  const TradeoffResult c = *ComputeTradeoff(data, 0, o);  // other seed
  bool differs = false;
  for (size_t i = 0; i < a.curve.size(); ++i) differs |= a.curve[i].variety != c.curve[i].variety;
  CHECK(differs);
}

TEST_CASE("tradeoff: degenerate curve at r = 0.4 and validation", "[tradeoff]") {
  // DESIGN §4: at r = 0.4 a held-out grid face has at most 6 neighbours within r, so with
  // n = 6 hold-one-out almost never predicts positive; precision is then NaN, not 0 or 1.
  const PvlData data = *PvlData::Create(Sweep());
  TradeoffOptions o;
  o.m_min = 8;
  o.m_max = 9;
  o.pvl.r = 0.4;
  const TradeoffResult res = *ComputeTradeoff(data, 3, o);
  for (const TradeoffPoint& pt : res.curve) {
    CHECK(pt.predicted_positive <= 8);
    CHECK(std::isnan(pt.precision) == (pt.predicted_positive == 0));
  }
  o = {};
  o.m_min = 5;
  o.m_max = 4;
  CHECK(ComputeTradeoff(data, 3, o).error().field() == "m_max");
  o = {};
  o.precision_floor = 2;
  CHECK(ComputeTradeoff(data, 3, o).error().field() == "precision_floor");
  o = {};
  CHECK(ComputeTradeoff(data, 7, o).error().field() == "level");
  o = {};
  o.variety_grid_bits = 25;
  CHECK(ComputeTradeoff(data, 3, o).error().field() == "variety_grid_bits");
}

TEST_CASE("tradeoff: m beyond a fold's positives gives what a fresh computation gives",
          "[tradeoff]") {
  // The curve reuses a fold's classifier and cover once m keeps all its positives; each
  // point of the curve must equal the same m computed on its own (no reuse possible).
  const PvlData data = *PvlData::Create(Sweep());
  for (int level : {1, 3}) {
    int positives = 0;
    for (int i = 0; i < data.size(); ++i) positives += data.label(i) == level ? 1 : 0;
    const TradeoffOptions o = CoarseOptions(std::max(1, positives - 3), positives + 4, 9);
    const TradeoffResult curve = *ComputeTradeoff(data, level, o);
    REQUIRE(curve.curve.size() == static_cast<std::size_t>(o.m_max - o.m_min + 1));
    for (const TradeoffPoint& pt : curve.curve) {
      TradeoffOptions one = o;
      one.m_min = one.m_max = pt.m;
      const TradeoffResult alone = *ComputeTradeoff(data, level, one);
      REQUIRE(alone.curve.size() == 1);
      const TradeoffPoint& want = alone.curve.front();
      INFO("level " << level << " m " << pt.m << " positives " << positives);
      CHECK(pt.predicted_positive == want.predicted_positive);
      CHECK(pt.true_positive == want.true_positive);
      CHECK(pt.empty_folds == want.empty_folds);
      CHECK(pt.variety_folds == want.variety_folds);
      CHECK((pt.variety == want.variety || (std::isnan(pt.variety) && std::isnan(want.variety))));
    }
  }
}

TEST_CASE("tradeoff: beyond the positives the curve is flat and m = auto stays at or below them",
          "[tradeoff]") {
  const PvlData data = *PvlData::Create(Sweep());
  for (int level = 0; level < data.num_levels(); ++level) {
    int positives = 0;
    for (int i = 0; i < data.size(); ++i) positives += data.label(i) == level ? 1 : 0;
    TradeoffOptions o = CoarseOptions(1, positives + 6, 4);
    o.precision_floor = 0.0;  // every m qualifies: auto is the largest variety overall
    const TradeoffResult res = *ComputeTradeoff(data, level, o);
    const TradeoffPoint& at = res.curve[static_cast<std::size_t>(positives - 1)];
    REQUIRE(at.m == positives);
    for (int m = positives + 1; m <= o.m_max; ++m) {
      const TradeoffPoint& pt = res.curve[static_cast<std::size_t>(m - 1)];
      INFO("level " << level << " m " << m);
      CHECK(pt.predicted_positive == at.predicted_positive);
      CHECK(pt.true_positive == at.true_positive);
      CHECK((pt.variety == at.variety || (std::isnan(pt.variety) && std::isnan(at.variety))));
    }
    if (res.auto_m) {
      CHECK(*res.auto_m <= positives);
    }
  }
}
