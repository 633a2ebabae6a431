// Tests of smiled/tradeoff.h: hold-one-out precision and sampled variety over m (the
// report's §6.2; DESIGN §4).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "smiled/tradeoff.h"
#include "sweep_fixture.h"

using namespace smiled;
using smiled::test::Sweep;

TEST_CASE("tradeoff: hold-one-out precision matches a direct computation", "[tradeoff]") {
  const PvlData data = *PvlData::Create(Sweep());
  TradeoffOptions o;
  o.m_min = 6;
  o.m_max = 9;
  o.seed = 5;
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

TEST_CASE("tradeoff: deterministic for a seed", "[tradeoff]") {
  const PvlData data = *PvlData::Create(Sweep());
  TradeoffOptions o;
  o.m_min = 8;
  o.m_max = 9;
  o.seed = 11;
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
}

TEST_CASE("tradeoff: m beyond a fold's positives gives what a fresh computation gives",
          "[tradeoff]") {
  // The curve reuses a fold's classifier and cover once m keeps all its positives; each
  // point of the curve must equal the same m computed on its own (no reuse possible).
  const PvlData data = *PvlData::Create(Sweep());
  for (int level : {1, 3}) {
    int positives = 0;
    for (int i = 0; i < data.size(); ++i) positives += data.label(i) == level ? 1 : 0;
    TradeoffOptions o;
    o.m_min = std::max(1, positives - 3);
    o.m_max = positives + 4;
    o.seed = 9;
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
    TradeoffOptions o;
    o.m_min = 1;
    o.m_max = positives + 6;
    o.seed = 4;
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
