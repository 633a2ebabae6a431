// Benchmarks of the trade-off curve (issue 19 §3; DESIGN §4 "tradeoff"): one case per
// timing goal, on the seeded surveys of tests/core/survey_fixture.h (level 3, r = auto,
// n = 6, t = 0.3, seed 1):
//   BM_TradeoffCorners      the 32-face corner set, m = 1..8          (goal <= 0.5 s)
//   BM_TradeoffAutoRange/250 250 faces, m = 1..#positives (= m = auto's range, 1..62):
//                            m = auto at 250 faces (counter auto_m)   (goal <= 1 s)
//   BM_TradeoffRange/2000   2,000 faces, m = 1..100                    (goal <= 5 s)
//   BM_TradeoffOneM/5000    5,000 faces, one m (m = 8)                 (goal <= 1 s)
//   BM_EstimatedCurve/...   the estimated precision per m of the same curves (below)
// Run: tradeoff_bench --benchmark_filter=... (each case is one timed iteration).
#include <benchmark/benchmark.h>

#include "core/region_fixture.h"
#include "core/survey_fixture.h"
#include "smiled/region.h"
#include "smiled/tradeoff.h"

using namespace smiled;

namespace {

const PvlData& Survey(int faces) {
  static std::vector<std::pair<int, PvlData>> cache;
  for (auto& [n, d] : cache)
    if (n == faces) return d;
  cache.emplace_back(
      faces, *PvlData::Create(faces == 32 ? test::CornerSurvey() : test::RandomSurvey(faces, 7)));
  return cache.back().second;
}

void Run(benchmark::State& state, const PvlData& data, int m_min, int m_max) {
  TradeoffOptions o;
  o.m_min = m_min;
  o.m_max = m_max;
  o.seed = 1;
  int predicted = 0, auto_m = 0;
  for (auto _ : state) {
    auto res = ComputeTradeoff(data, 3, o);
    if (!res) {
      state.SkipWithError(res.error().message().c_str());
      return;
    }
    predicted = res->curve.back().predicted_positive;
    auto_m = res->auto_m.value_or(0);
    benchmark::DoNotOptimize(res->curve.data());
  }
  state.counters["faces"] = data.size();
  state.counters["m_max"] = m_max;
  state.counters["predicted_positive_at_m_max"] = predicted;
  state.counters["auto_m"] = auto_m;  // 0 when unset
}

void BM_TradeoffCorners(benchmark::State& state) { Run(state, Survey(32), 1, 8); }
BENCHMARK(BM_TradeoffCorners)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_TradeoffAutoRange(benchmark::State& state) {
  const PvlData& data = Survey(static_cast<int>(state.range(0)));
  int positives = 0;
  for (int i = 0; i < data.size(); ++i) positives += data.label(i) == 3 ? 1 : 0;
  Run(state, data, 1, std::min(positives, 100));
}
BENCHMARK(BM_TradeoffAutoRange)->Arg(250)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_TradeoffRange(benchmark::State& state) {
  Run(state, Survey(static_cast<int>(state.range(0))), 1, static_cast<int>(state.range(1)));
}
BENCHMARK(BM_TradeoffRange)
    ->Args({2000, 100})
    ->Args({2000, 2})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

void BM_TradeoffOneM(benchmark::State& state) {
  Run(state, Survey(static_cast<int>(state.range(0))), 8, 8);
}
BENCHMARK(BM_TradeoffOneM)->Arg(5000)->Unit(benchmark::kMillisecond)->Iterations(1);

// The served curve's other half (server/model/model_perception.cpp EstimateCurve): the
// estimated precision per m through one PvlRegionEstimator, on the region fixture's survey
// of `faces` faces (a GP conditioned at fixed hyperparameters, untimed), level 1, over
// m = m_min..m_max. Counters: evaluated (posterior evaluations; 500 per m without reuse).
//   BM_EstimatedCurve/2000/1/100   the curve of BM_TradeoffRange/2000 (goal: both <= 5 s)
//   BM_EstimatedCurve/5000/313/313 one m at 5,000 faces (the default m, ceil(P / 4) of about
//                                  1,250 positives; m = 8's region is empty)  (goal <= 1 s)
void BM_EstimatedCurve(benchmark::State& state) {
  test::SurveyOptions so;
  so.faces = static_cast<int>(state.range(0));
  so.se = 0.2;
  so.length_scale = 0.3;
  const test::RegionSurvey s = test::MakeSurvey(so);
  const int level = 1;
  std::size_t evaluated = 0, skipped = 0;
  for (auto _ : state) {
    PvlRegionEstimator chain(s.gp, s.boundaries, level, 500, 17002, TradeoffOptions::FoldCover());
    for (int m = static_cast<int>(state.range(1)); m <= state.range(2); ++m) {
      PvlOptions o;
      o.m = m;
      auto classifier = PvlClassifier::Train(*s.data, level, o);
      if (!classifier) {
        state.SkipWithError(classifier.error().message().c_str());
        return;
      }
      auto e = chain.Next(std::make_shared<const PvlClassifier>(std::move(*classifier)));
      benchmark::DoNotOptimize(e);
    }
    evaluated = chain.evaluated();
    skipped = chain.skipped();
  }
  state.counters["evaluated"] = static_cast<double>(evaluated);
  state.counters["sd_skipped"] = static_cast<double>(skipped);  // confidence certainly 1
}
BENCHMARK(BM_EstimatedCurve)
    ->Args({2000, 1, 100})
    ->Args({5000, 313, 313})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
