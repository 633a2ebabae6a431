// Benchmarks of smiles in motion (DESIGN §13; issue 16).
//
// BM_Animations10At30Fps: animations per second of the JSON animation answer's work for
// count = 10 at 30 fps and the default timing (onset 400, hold 500, offset 600 ms, delays
// below 125 ms): the default smile solve on facecap (SmileSolver), the clip
// (MakeClip) and its JSON serialisation (ClipJson + dump), on the demo model's smiles
// (tests/data/demo_level_points.json). Sampling is not included (region_bench measures it).
// Skips when the rig is absent.
//
// BM_SpreadMinDistance/count: greedy farthest-point spread sets (smiled/spread.h) over a
// pool of 50 × count uniform points of the unit cube, against the first `count` points of
// the pool (iid); counters: median min_distance over 20 seeds of each, and their ratio.
//
//   SMILED_SOURCE_DIR=$PWD build/dev/tests/bench/animation_bench --benchmark_repetitions=3
//       --benchmark_report_aggregates_only=true
#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>
#include <nlohmann/json.hpp>

#include "server/api/animation_routes.h"
#include "smiled/animation.h"
#include "smiled/random.h"
#include "smiled/rig_io.h"
#include "smiled/smile_defaults.h"
#include "smiled/spread.h"

namespace smiled {
namespace {

std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// tests/data/demo_level_points.json, beside this file or under $SMILED_SOURCE_DIR (a ccache
// base directory makes __FILE__ relative to the build directory).
std::vector<FeatureVector> DemoHighPoints() {
  const std::string here = __FILE__;
  std::string text = ReadText(here.substr(0, here.rfind('/')) + "/../data/demo_level_points.json");
  if (const char* src = std::getenv("SMILED_SOURCE_DIR"); text.empty() && src != nullptr) {
    text = ReadText(std::string(src) + "/tests/data/demo_level_points.json");
  }
  std::vector<FeatureVector> out;
  if (text.empty()) return out;
  const nlohmann::json doc = nlohmann::json::parse(text);
  for (const auto& p : doc["levels"]["High"]) {
    out.emplace_back(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
  }
  return out;
}

void BM_Animations10At30Fps(benchmark::State& state) {
  const Result<Rig> rig =
      ParseCompactRig(ReadText(std::string(SMILED_RIGS_DIR) + "/facecap.rig.json"));
  const std::vector<FeatureVector> points = DemoHighPoints();
  if (!rig) {
    state.SkipWithError(("facecap.rig.json: " + rig.error().message()).c_str());
    return;
  }
  if (points.empty()) {
    state.SkipWithError("demo_level_points.json not found (set SMILED_SOURCE_DIR)");
    return;
  }
  Result<SmileSolver> solver = SmileSolver::Create(*rig);
  if (!solver) {
    state.SkipWithError("no smile solver");
    return;
  }
  SolverSummary summary = solver->MakeSummary();
  Rng delays = MakeRng(1, server::kAnimationDelayStream);
  std::size_t next = 0, bytes = 0;
  for (auto _ : state) {
    nlohmann::json clips = nlohmann::json::array();
    for (int i = 0; i < 10; ++i) {
      const std::size_t stage = solver->Solve(points[next++ % points.size()], &summary);
      const std::vector<std::string>& shapes = solver->stages()[stage].shapes;
      std::vector<double> apex;
      for (const std::string& name : shapes) {
        apex.push_back(summary.weights(FindBlendshape(*rig, name)));
      }
      const ClipDelay delay = SampleClipDelay(0.125, delays);
      clips.push_back(server::ClipJson(*MakeClip(shapes, apex, ClipTiming{}, delay), delay));
    }
    bytes = clips.dump().size();
    benchmark::DoNotOptimize(bytes);
  }
  state.counters["animations_per_s"] = benchmark::Counter(
      10.0 * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["json_bytes_per_10"] = static_cast<double>(bytes);
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return 0.5 * (v[(v.size() - 1) / 2] + v[v.size() / 2]);
}

void BM_SpreadMinDistance(benchmark::State& state) {
  const auto count = static_cast<std::size_t>(state.range(0));
  std::vector<double> spread, iid;
  for (auto _ : state) {
    spread.clear();
    iid.clear();
    for (std::uint64_t seed = 1; seed <= 20; ++seed) {
      Rng rng = MakeRng(seed);
      Eigen::MatrixXd pool(static_cast<Eigen::Index>(count * kSpreadPoolFactor), 3);
      for (Eigen::Index i = 0; i < pool.size(); ++i) pool.data()[i] = Uniform01(rng);
      spread.push_back(SelectSpread(pool, count)->min_distance);
      iid.push_back(MinPairwiseDistance(pool.topRows(static_cast<Eigen::Index>(count))));
    }
  }
  state.counters["median_spread"] = Median(spread);
  state.counters["median_iid"] = Median(iid);
  state.counters["ratio"] = Median(spread) / Median(iid);
}

BENCHMARK(BM_Animations10At30Fps)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SpreadMinDistance)->Arg(8)->Arg(32)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace smiled

BENCHMARK_MAIN();
