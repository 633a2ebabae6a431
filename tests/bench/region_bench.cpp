// Benchmarks of the calibrated region sampler (issue 13; DESIGN §11): accepted samples/s
// per level and region at 64 and 2,000 faces (goals: ≥ 1 M/s at 64 faces, ≥ 100 k/s at
// 2,000 faces), and the cover build time.
//
// Surveys: tests/core/region_fixture.h. 64 faces = the default sweep with its synthetic
// rating, se 0.15, ℓ = 0.5; 2,000 faces = uniform stimuli with the same rating plus noise of
// sd 0.2, se 0.2, ℓ = 0.3. σ_f = 1, σ_n = 0.05, μ0 = mean rating; PVL m = 8, n = 6, t = 0.3,
// r = auto. The perception model is conditioned at these fixed θ (no fit).
//
// Run: region_bench --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
// (2,000-face covers take ~20 s each to build: filter with --benchmark_filter=.../64/...).
// Counters: samples_per_s (accepted samples per second, one thread), acceptance, cells,
// build_ms.
#include <benchmark/benchmark.h>

#include <map>
#include <memory>
#include <tuple>
#include <vector>

#include "core/region_fixture.h"
#include "smiled/region.h"

using namespace smiled;
using smiled::test::MakeSurvey;
using smiled::test::RegionSurvey;
using smiled::test::SurveyOptions;

namespace {

const RegionSurvey& Survey(int faces) {
  static std::map<int, RegionSurvey> cache;
  auto it = cache.find(faces);
  if (it == cache.end()) {
    SurveyOptions o;
    o.faces = faces;
    if (faces != 64) {
      o.se = 0.2;
      o.length_scale = 0.3;
    }
    it = cache.emplace(faces, MakeSurvey(o)).first;
  }
  return it->second;
}

// The σ grid of a survey's model (built once per survey).
std::shared_ptr<const PosteriorSdGrid> Grid(int faces) {
  static std::map<int, std::shared_ptr<const PosteriorSdGrid>> cache;
  auto it = cache.find(faces);
  if (it == cache.end()) {
    const RegionSurvey& s = Survey(faces);
    it = cache
             .emplace(faces,
                      *PosteriorSdGrid::Build(s.gp, s.data->domain_lower(), s.data->domain_upper()))
             .first;
  }
  return it->second;
}

RegionSpec Spec(int faces, int level, bool perception, double c, bool grid = false) {
  RegionSpec spec = smiled::test::LevelSpec(
      Survey(faces), perception ? RegionKind::kPerception : RegionKind::kPvl, level, c);
  if (grid) spec.sd_grid = Grid(faces);
  return spec;
}

// Covers are built once per (faces, level, kind, c, grid) and shared by the repetitions.
const RegionCover& Cover(int faces, int level, bool perception, int c_percent, bool grid = false) {
  static std::map<std::tuple<int, int, bool, int, bool>, std::unique_ptr<RegionCover>> cache;
  auto key = std::make_tuple(faces, level, perception, c_percent, grid);
  auto it = cache.find(key);
  if (it == cache.end()) {
    auto cover = RegionCover::Build(Spec(faces, level, perception, c_percent / 100.0, grid));
    it = cache.emplace(key, std::make_unique<RegionCover>(std::move(*cover))).first;
  }
  return *it->second;
}

// args: faces, level, region (0 = pvl, 1 = perception), c × 100, σ grid (0 = none, 1 = the
// survey model's PosteriorSdGrid at the default options)
void BM_SampleRegion(benchmark::State& state) {
  const RegionCover& cover =
      Cover(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)), state.range(2) != 0,
            static_cast<int>(state.range(3)), state.range(4) != 0);
  SampleOptions so;
  so.count = state.range(0) > 100 ? 2'000 : 100'000;
  std::size_t accepted = 0, proposals = 0;
  for (auto _ : state) {
    ++so.seed;
    auto res = SampleRegion(cover, so);
    benchmark::DoNotOptimize(res->scaled.data());
    accepted += res->accepted;
    proposals += res->proposals;
  }
  state.counters["samples_per_s"] =
      benchmark::Counter(static_cast<double>(accepted), benchmark::Counter::kIsRate);
  state.counters["acceptance"] =
      proposals == 0 ? 0.0 : static_cast<double>(accepted) / static_cast<double>(proposals);
  state.counters["cells"] =
      static_cast<double>(cover.stats().cover.in_cells + cover.stats().cover.boundary_cells);
  state.counters["build_ms"] = cover.stats().cover.build_seconds * 1e3;
}
BENCHMARK(BM_SampleRegion)
    ->ArgsProduct({{64}, {0, 1, 2, 3}, {0, 1}, {90}, {0}})
    ->ArgsProduct({{2000}, {0, 1, 2, 3}, {0, 1}, {90}, {0, 1}})
    ->Unit(benchmark::kMillisecond);

// The σ grid at 2,000 faces: its build, and one Sd() call.
void BM_SdGridBuild(benchmark::State& state) {
  const RegionSurvey& s = Survey(static_cast<int>(state.range(0)));
  std::size_t nodes = 0;
  for (auto _ : state) {
    auto grid = PosteriorSdGrid::Build(s.gp, s.data->domain_lower(), s.data->domain_upper());
    nodes = (*grid)->nodes();
    benchmark::DoNotOptimize(nodes);
  }
  state.counters["nodes"] = static_cast<double>(nodes);
  state.counters["mb"] = static_cast<double>(Grid(static_cast<int>(state.range(0)))->bytes()) / 1e6;
}
BENCHMARK(BM_SdGridBuild)->Arg(2000)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_SdGridQuery(benchmark::State& state) {
  const RegionSurvey& s = Survey(2000);
  const auto grid = Grid(2000);
  Rng rng = MakeRng(3);
  std::vector<double> pts(3 * 4096);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const auto k = static_cast<Eigen::Index>(i % 3);
    pts[i] = UniformReal(rng, s.data->domain_lower()(k), s.data->domain_upper()(k));
  }
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(grid->Sd(pts.data() + 3 * (i++ % 4096)));
  }
  state.counters["queries_per_s"] =
      benchmark::Counter(static_cast<double>(i), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_SdGridQuery);

// args: faces, level, region, c × 100: the cover build alone.
void BM_RegionCoverBuild(benchmark::State& state) {
  const RegionSpec spec = Spec(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)),
                               state.range(2) != 0, static_cast<double>(state.range(3)) / 100.0);
  for (auto _ : state) {
    auto cover = RegionCover::Build(spec);
    benchmark::DoNotOptimize(cover->stats().cover.in_cells);
  }
}
BENCHMARK(BM_RegionCoverBuild)
    ->ArgsProduct({{64}, {0, 1, 2, 3}, {0, 1}, {90, 50}})
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
