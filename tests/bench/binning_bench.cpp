// Rebinning benchmarks (issue 3): 1,000 and 100,000 faces with k_max 4 and 8, classic rule.
// Issue 19: the selection-aware rule (B = 999) at 64, 500 and 2,000 faces, on surveys with
// four latent levels (k = 4 is tried first and wins: the ANOVA null + one adjacent null)
// and two (k = 4, 3 and 2 are tried: the ANOVA null + three adjacent nulls).
//   build/<dir>/tests/bench/binning_bench --benchmark_repetitions=5
//       --benchmark_report_aggregates_only=true
// The selection-aware figures' CPU column is the process's (the draws run on up to 4 threads).
// The face means are means of 5..40 simulated 1..7 ratings around the latent levels, so
// the data look like a survey (many tied means) and several k are tried before one passes.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>

#include "smiled/binning.h"
#include "smiled/random.h"

namespace {

std::vector<smiled::FaceMean> SurveyMeans(std::size_t faces, std::uint64_t seed,
                                          std::uint64_t levels = 4) {
  smiled::Rng rng = smiled::MakeRng(seed);
  std::vector<smiled::FaceMean> out;
  out.reserve(faces);
  for (std::size_t f = 0; f < faces; ++f) {
    const double step = 4.5 / static_cast<double>(levels - 1);
    const double level = 1.5 + step * static_cast<double>(smiled::UniformIndex(rng, levels));
    const auto n = 5 + smiled::UniformIndex(rng, 36);
    double sum = 0.0, sum2 = 0.0;
    for (std::uint64_t i = 0; i < n; ++i) {
      double r = level + 3.0 * (smiled::Uniform01(rng) - 0.5);
      r = r < 1.0 ? 1.0 : (r > 7.0 ? 7.0 : r);
      const auto q = static_cast<double>(static_cast<int>(r + 0.5));
      sum += q;
      sum2 += q * q;
    }
    const double nn = static_cast<double>(n);
    const double mean = sum / nn;
    const double var = std::max(0.0, (sum2 - nn * mean * mean) / (nn - 1.0));
    std::string id(1, 'f');  // appended piecewise: GCC 12 -Wrestrict false positive
    id += std::to_string(f);
    out.push_back({id, mean, static_cast<std::int64_t>(n), std::sqrt(var)});
  }
  return out;
}

void BM_Rebin(benchmark::State& state) {
  const auto faces = SurveyMeans(static_cast<std::size_t>(state.range(0)), 42);
  smiled::RebinOptions options;
  options.k_max = state.range(1);
  options.selection.decision = smiled::KDecision::kClassic;
  std::int64_t chosen = 0;
  for (auto _ : state) {
    auto r = smiled::Rebin(faces, options);
    if (!r) state.SkipWithError(r.error().ToString().c_str());
    chosen = r ? r->k : -1;
    benchmark::DoNotOptimize(chosen);
  }
  state.counters["chosen_k"] = static_cast<double>(chosen);
}
BENCHMARK(BM_Rebin)
    ->ArgNames({"faces", "k_max"})
    ->Args({1000, 4})
    ->Args({1000, 8})
    ->Args({100000, 4})
    ->Args({100000, 8})
    ->Unit(benchmark::kMillisecond);

// Issue 19: the selection-aware Rebin, B = 999 (goal: <= 200 ms at 2,000 faces).
void BM_RebinSelectionAware(benchmark::State& state) {
  const auto faces = SurveyMeans(static_cast<std::size_t>(state.range(0)), 42,
                                 static_cast<std::uint64_t>(state.range(1)));
  const smiled::RebinOptions options;
  std::int64_t chosen = 0;
  for (auto _ : state) {
    auto r = smiled::Rebin(faces, options);
    if (!r) state.SkipWithError(r.error().ToString().c_str());
    chosen = r ? r->k : -1;
    benchmark::DoNotOptimize(chosen);
  }
  state.counters["chosen_k"] = static_cast<double>(chosen);
}
BENCHMARK(BM_RebinSelectionAware)
    ->ArgNames({"faces", "levels"})
    ->Args({64, 4})
    ->Args({500, 4})
    ->Args({2000, 4})
    ->Args({64, 2})
    ->Args({500, 2})
    ->Args({2000, 2})
    ->MeasureProcessCPUTime()  // the CPU column counts the draws' helper threads too
    ->Unit(benchmark::kMillisecond);

void BM_OptimalPartitions(benchmark::State& state) {
  const auto faces = SurveyMeans(static_cast<std::size_t>(state.range(0)), 43);
  std::vector<double> v;
  for (const auto& f : faces) v.push_back(f.mean);
  std::sort(v.begin(), v.end());
  for (auto _ : state) {
    auto p = smiled::OptimalPartitions(v, state.range(1));
    benchmark::DoNotOptimize(p);
  }
}
BENCHMARK(BM_OptimalPartitions)
    ->ArgNames({"faces", "k_max"})
    ->Args({100000, 8})
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
