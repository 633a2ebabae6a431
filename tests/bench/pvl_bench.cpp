// Benchmarks of PVL (issue 4; DESIGN §4): sampling throughput of the exact cover sampler
// vs naive box rejection, cover build time, predictions/s, trade-off curve time.
//
// The 64-face model (tests/core/sweep_fixture.h): the default 4×4×4 sweep (DESIGN §2),
// minmax scaled, with a synthetic deterministic mean rating
//     rating = 2 + 0.11·angle + 7.3·(extension − 0.34) − 31·(dental − 0.13)²
// (increasing with angle and extension, peaked in dental show) cut into 4 bins of 16 faces
// by quartiles (None, Low, Medium, High = 0..3). PVL m = 8, n = 6, t = 0.3, r = auto
// (0.4950) or r = 0.4.
//
// Run: pvl_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
// Counters: samples_per_s (accepted samples per second, one thread), acceptance (accepted /
// proposals), cells, build_ms.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <vector>

#include "core/sweep_fixture.h"
#include "smiled/pvl.h"
#include "smiled/sampler.h"
#include "smiled/tradeoff.h"

using namespace smiled;
using smiled::test::SweepData;

namespace {

PvlClassifier Classifier(int level, double r) {
  PvlOptions o;
  if (r > 0) o.r = r;
  return *PvlClassifier::Train(SweepData(), level, o);
}

// The timed loop of the sampling benchmarks: one `sample(so)` per iteration, with the seed
// advanced each time; sets the samples_per_s and acceptance counters.
template <typename SampleFn>
void RunSampling(benchmark::State& state, SampleOptions so, SampleFn sample) {
  std::size_t accepted = 0, proposals = 0;
  for (auto _ : state) {
    ++so.seed;
    auto res = sample(so);
    benchmark::DoNotOptimize(res->scaled.data());
    accepted += res->accepted;
    proposals += res->proposals;
  }
  state.counters["samples_per_s"] =
      benchmark::Counter(static_cast<double>(accepted), benchmark::Counter::kIsRate);
  state.counters["acceptance"] = static_cast<double>(accepted) / static_cast<double>(proposals);
}

// args: level, r×1000 (0 = auto)
void BM_SampleExact(benchmark::State& state) {
  const int level = static_cast<int>(state.range(0));
  const double r = static_cast<double>(state.range(1)) / 1000.0;
  const PvlCover cover = *PvlCover::Build(Classifier(level, r));
  SampleOptions so;
  so.count = 100'000;
  RunSampling(state, so, [&](const SampleOptions& o) { return SampleExact(cover, o); });
  state.counters["cells"] =
      static_cast<double>(cover.stats().in_cells + cover.stats().boundary_cells);
  state.counters["accept_bound"] = cover.stats().acceptance_lower_bound;
}
BENCHMARK(BM_SampleExact)->ArgsProduct({{0, 1, 2, 3}, {0, 400}})->Unit(benchmark::kMillisecond);

void BM_SampleNaive(benchmark::State& state) {
  const int level = static_cast<int>(state.range(0));
  const double r = static_cast<double>(state.range(1)) / 1000.0;
  const PvlClassifier clf = Classifier(level, r);
  SampleOptions so;
  so.count = 2'000;
  so.max_attempts = 100'000'000;
  RunSampling(state, so, [&](const SampleOptions& o) { return SampleNaive(clf, o); });
}
BENCHMARK(BM_SampleNaive)->ArgsProduct({{0, 1, 2, 3}, {0, 400}})->Unit(benchmark::kMillisecond);

void BM_CoverBuild(benchmark::State& state) {
  const int level = static_cast<int>(state.range(0));
  const double r = static_cast<double>(state.range(1)) / 1000.0;
  const PvlClassifier clf = Classifier(level, r);
  std::size_t cells = 0;
  for (auto _ : state) {
    auto cover = PvlCover::Build(clf);
    cells = cover->stats().in_cells + cover->stats().boundary_cells;
    benchmark::DoNotOptimize(cells);
  }
  state.counters["cells"] = static_cast<double>(cells);
}
BENCHMARK(BM_CoverBuild)->ArgsProduct({{0, 1, 2, 3}, {0, 400}})->Unit(benchmark::kMillisecond);

// Train + build for one level (what the server does on a non-default request).
void BM_TrainAndBuild(benchmark::State& state) {
  for (auto _ : state) {
    auto cover = PvlCover::Build(Classifier(3, 0.0));
    benchmark::DoNotOptimize(cover->stats().in_cells);
  }
}
BENCHMARK(BM_TrainAndBuild)->Unit(benchmark::kMillisecond);

// Predictions per second with `range(0)` random training points in [0,1]^3, 4 levels.
void BM_Predict(benchmark::State& state) {
  const auto size = static_cast<int>(state.range(0));
  static std::vector<std::pair<int, PvlClassifier>> cache;
  const PvlClassifier* clf = nullptr;
  for (auto& [s, c] : cache)
    if (s == size) clf = &c;
  if (!clf) {
    if (size == 64) {
      cache.emplace_back(size, Classifier(3, 0.0));
    } else {
      Rng rng = MakeRng(7);
      PvlDataset ds;
      ds.features.resize(size, 3);
      for (int i = 0; i < size; ++i) {
        for (int k = 0; k < 3; ++k) ds.features(i, k) = Uniform01(rng);
        char id[24];
        std::snprintf(id, sizeof id, "p%07d", i);
        ds.ids.push_back(id);
        ds.labels.push_back(static_cast<int>(UniformIndex(rng, 4)));
      }
      ds.num_levels = 4;
      ds.scaling = *Scaling::Fit(ScalingMethod::kMinMax, ds.features);
      auto data = *PvlData::Create(ds);
      cache.emplace_back(size, *PvlClassifier::Train(data, 3, PvlOptions{}));
    }
    clf = &cache.back().second;
  }
  Rng rng = MakeRng(11);
  std::vector<double> q(3 * 4096);
  for (double& v : q) v = Uniform01(rng);
  std::size_t i = 0, positive = 0;
  for (auto _ : state) {
    positive += clf->Predict(q.data() + 3 * (i++ & 4095)) ? 1 : 0;
  }
  benchmark::DoNotOptimize(positive);
  state.counters["predictions_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["r"] = clf->params().r;
}
BENCHMARK(BM_Predict)->Arg(64)->Arg(100'000);

// The trade-off curve for one level, 64 faces, m = 1..20 (64 folds × 20 m).
void BM_Tradeoff(benchmark::State& state) {
  const int level = static_cast<int>(state.range(0));
  TradeoffOptions o;
  o.m_min = 1;
  o.m_max = 20;
  o.seed = 1;
  for (auto _ : state) {
    auto res = ComputeTradeoff(SweepData(), level, o);
    benchmark::DoNotOptimize(res->curve.data());
  }
}
BENCHMARK(BM_Tradeoff)->Arg(2)->Arg(3)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
