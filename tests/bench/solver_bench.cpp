// Benchmarks of the blendshape solve (DESIGN §5) on the shared facecap rig: solves per
// second with all 52 shapes and with a 12-shape mouth subset, iterations per solve, and
// the time to load facecap.glb (meshopt + quantised). Skips when the rig is absent.
// Issue 20: the default smile solve (smiled/smile_defaults.h: both corners, staged shape
// sets) next to today's all-52 regularised solve, on the same random all-52 targets and on
// the demo model's smiles at every level (tests/data/demo_level_points.json). Issue 17: the
// reach proof that lets the default smile solve skip a stage it would screen out.
//
//   build/solver/tests/bench/solver_bench --benchmark_repetitions=5
//       --benchmark_report_aggregates_only=true
#include <algorithm>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>
#include <nlohmann/json.hpp>

#include "smiled/random.h"
#include "smiled/rig.h"
#include "smiled/rig_io.h"
#include "smiled/smile_defaults.h"
#include "smiled/solver.h"

namespace smiled {
namespace {

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

const Rig* FacecapRig() {
  static const Result<Rig> rig =
      ParseCompactRig(ReadFile(std::string(SMILED_RIGS_DIR) + "/facecap.rig.json"));
  return rig.has_value() ? &*rig : nullptr;
}

const std::vector<std::string> kMouth = {
    "jawOpen",           "mouthSmileLeft",     "mouthSmileRight",     "mouthFrownLeft",
    "mouthFrownRight",   "mouthStretchLeft",   "mouthStretchRight",   "mouthUpperUpLeft",
    "mouthUpperUpRight", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthPucker"};

// Reachable targets: features of random weights of the solved shapes.
std::vector<FeatureVector> Targets(const Rig& rig, const std::vector<std::string>& subset, int n) {
  Rng rng = MakeRng(42);
  std::vector<FeatureVector> out;
  while (static_cast<int>(out.size()) < n) {
    Eigen::VectorXd w = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(rig.blendshapes.size()));
    for (std::size_t b = 0; b < rig.blendshapes.size(); ++b) {
      const bool active = subset.empty() || std::find(subset.begin(), subset.end(),
                                                      rig.blendshapes[b].name) != subset.end();
      if (active) w(static_cast<Eigen::Index>(b)) = Uniform01(rng) * (subset.empty() ? 0.5 : 1.0);
    }
    if (Result<FeatureVector> f = RigFeatures(rig, w)) out.push_back(*f);
  }
  return out;
}

void Solve(benchmark::State& state, const std::vector<std::string>& subset, double lambda) {
  const Rig* rig = FacecapRig();
  if (rig == nullptr) {
    state.SkipWithError("facecap.rig.json not found (SMILED_RIGS_DIR)");
    return;
  }
  SolverOptions options;
  options.blendshapes = subset;
  options.regularization = lambda;
  BlendshapeSolver solver = *BlendshapeSolver::Create(*rig, options);
  SolverSummary summary = solver.MakeSummary();
  const std::vector<FeatureVector> targets = Targets(*rig, subset, 256);
  std::vector<int> iterations;
  std::size_t i = 0, reachable = 0;
  for (auto _ : state) {
    solver.Solve(targets[i % targets.size()], &summary);
    benchmark::DoNotOptimize(summary.cost);
    if (iterations.size() < 4096) iterations.push_back(summary.iterations);
    reachable += summary.reachable ? 1 : 0;
    ++i;
  }
  std::sort(iterations.begin(), iterations.end());
  state.counters["solves_per_s"] =
      benchmark::Counter(static_cast<double>(i), benchmark::Counter::kIsRate);
  state.counters["median_iterations"] =
      iterations.empty() ? 0.0 : iterations[iterations.size() / 2];
  state.counters["reachable_fraction"] =
      i == 0 ? 0.0 : static_cast<double>(reachable) / static_cast<double>(i);
}

void BM_SolveMouth12(benchmark::State& state) { Solve(state, kMouth, 0.0); }
void BM_SolveMouth12Regularised(benchmark::State& state) { Solve(state, kMouth, 1e-3); }
void BM_SolveAll52(benchmark::State& state) { Solve(state, {}, 0.0); }
void BM_SolveAll52Regularised(benchmark::State& state) { Solve(state, {}, 1e-3); }

// The demo model's smiles, all levels (the runtime call's targets).
std::vector<FeatureVector> DemoTargets() {
  // tests/data, found next to this source file (the bench targets have no data-dir define).
  const std::string here = __FILE__;
  const std::string text =
      ReadFile(here.substr(0, here.rfind('/')) + "/../data/demo_level_points.json");
  std::vector<FeatureVector> out;
  if (text.empty()) return out;
  const nlohmann::json j = nlohmann::json::parse(text);
  for (const auto& [level, points] : j["levels"].items()) {
    for (const auto& p : points) {
      out.emplace_back(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
    }
  }
  return out;
}

// Solves per second of `solve` over `targets` (cycled).
template <typename Solver>
void Run(benchmark::State& state, Solver& solver, const std::vector<FeatureVector>& targets) {
  if (targets.empty()) {
    state.SkipWithError("no targets");
    return;
  }
  SolverSummary summary = solver.MakeSummary();
  std::size_t i = 0, reachable = 0;
  for (auto _ : state) {
    solver.Solve(targets[i % targets.size()], &summary);
    benchmark::DoNotOptimize(summary.cost);
    reachable += summary.reachable ? 1 : 0;
    ++i;
  }
  state.counters["solves_per_s"] =
      benchmark::Counter(static_cast<double>(i), benchmark::Counter::kIsRate);
  state.counters["reachable_fraction"] =
      i == 0 ? 0.0 : static_cast<double>(reachable) / static_cast<double>(i);
}

void SmileDefaults(benchmark::State& state, const std::vector<FeatureVector>& targets) {
  const Rig* rig = FacecapRig();
  if (rig == nullptr) {
    state.SkipWithError("facecap.rig.json not found (SMILED_RIGS_DIR)");
    return;
  }
  SmileSolver solver = *SmileSolver::Create(*rig);
  Run(state, solver, targets);
}

void All52Regularised(benchmark::State& state, const std::vector<FeatureVector>& targets) {
  const Rig* rig = FacecapRig();
  if (rig == nullptr) {
    state.SkipWithError("facecap.rig.json not found (SMILED_RIGS_DIR)");
    return;
  }
  SolverOptions options;
  options.regularization = 1e-3;
  BlendshapeSolver solver = *BlendshapeSolver::Create(*rig, options);
  Run(state, solver, targets);
}

void BM_SolveSmileDefaults(benchmark::State& state) {
  const Rig* rig = FacecapRig();
  SmileDefaults(state, rig != nullptr ? Targets(*rig, {}, 256) : std::vector<FeatureVector>{});
}
void BM_SolveSmileDefaultsDemo(benchmark::State& state) { SmileDefaults(state, DemoTargets()); }
void BM_SolveAll52RegularisedDemo(benchmark::State& state) {
  All52Regularised(state, DemoTargets());
}

// The reach proof alone (BlendshapeSolver::ProvablyUnreachable) on the smile stage over the
// demo smiles: its cost per target, and the share it rules out.
void BM_ReachProofDemo(benchmark::State& state) {
  const Rig* rig = FacecapRig();
  const std::vector<FeatureVector> targets = DemoTargets();
  if (rig == nullptr || targets.empty()) {
    state.SkipWithError("facecap.rig.json or the demo targets not found");
    return;
  }
  const SmileSolver smile = *SmileSolver::Create(*rig);
  const BlendshapeSolver& solver = smile.stages().front().solver;
  std::size_t i = 0, proven = 0;
  for (auto _ : state) {
    const bool p = solver.ProvablyUnreachable(targets[i % targets.size()]);
    benchmark::DoNotOptimize(p);
    proven += p ? 1 : 0;
    ++i;
  }
  state.counters["proven_fraction"] =
      i == 0 ? 0.0 : static_cast<double>(proven) / static_cast<double>(i);
}

void BM_LoadFacecapGlb(benchmark::State& state) {
  const std::string bytes = ReadFile(std::string(SMILED_RIGS_DIR) + "/facecap.glb");
  if (bytes.empty()) {
    state.SkipWithError("facecap.glb not found (SMILED_RIGS_DIR)");
    return;
  }
  const std::span<const std::uint8_t> glb(reinterpret_cast<const std::uint8_t*>(bytes.data()),
                                          bytes.size());
  GltfRigSpec spec;
  spec.mesh = 2;
  spec.upper_lip = *ParseLandmarkRef("1453");
  spec.lower_lip = *ParseLandmarkRef("1095");
  spec.mouth_corner_left = *ParseLandmarkRef("1538");
  spec.mouth_corner_right = *ParseLandmarkRef("1427");
  spec.pupil_left = *ParseLandmarkRef("node:grp_eyeRight");
  spec.pupil_right = *ParseLandmarkRef("node:grp_eyeLeft");
  for (auto _ : state) {
    Result<Rig> rig = LoadGltfRig(glb, spec);
    if (!rig) {
      state.SkipWithError(rig.error().ToString().c_str());
      return;
    }
    benchmark::DoNotOptimize(rig->neutral.data());
  }
}

BENCHMARK(BM_SolveMouth12);
BENCHMARK(BM_SolveMouth12Regularised);
BENCHMARK(BM_SolveAll52);
BENCHMARK(BM_SolveAll52Regularised);
BENCHMARK(BM_SolveSmileDefaults);
BENCHMARK(BM_SolveAll52RegularisedDemo);
BENCHMARK(BM_SolveSmileDefaultsDemo);
BENCHMARK(BM_ReachProofDemo);
BENCHMARK(BM_LoadFacecapGlb)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace smiled

BENCHMARK_MAIN();
