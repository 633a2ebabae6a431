// The retrain at many faces (issue 13: POST /v1/model/retrain at 2,000 faces took 225 s with
// four true clusters, past nginx's 120 s read timeout): TrainModel, the whole training the
// trainer runs behind the route (suppression, rebinning, PVL, the GP fit, leave-one-out, the
// default region covers and the estimated precision of each level's default settings), on a
// simulated survey without HTTP or storage.
//
// Survey: the faces of server/simulate/random_survey.h (uniform stimuli in the sweep's box,
// 8 ratings each, seed 17002), but each face's true quality is the mean of its cluster:
// `clusters` equal bands of lip-corner angle (−8..16°) with true means evenly spaced in
// 1.5..6 (one cluster: every face 4). A rating is that mean plus a rater bias N(0, 0.45²)
// and noise N(0, 0.7²), rounded and clamped to 1..7 as simulate.h rates.
//
//   build/dev/tests/bench/retrain_bench --benchmark_filter='BM_TrainPerception/2000/4'
// args: faces, clusters. Counters: k (the levels found), perception (1 when the model has a
// perception model). With SMILED_BENCH_DOCUMENT=PREFIX set, each case writes its model
// document to PREFIX-<faces>-<clusters>.json (to compare the published numbers of two
// builds).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <future>
#include <string>
#include <thread>
#include <vector>

#include <benchmark/benchmark.h>

#include "server/model/model.h"
#include "server/model/train_model.h"
#include "server/simulate/random_survey.h"
#include "smiled/random.h"

namespace smiled::server {
namespace {

storage::TrainingSnapshot ClusterSurvey(int faces, int clusters) {
  simulate::RandomSurveyOptions o;
  o.faces = faces;
  simulate::SimulatedSurvey survey = *simulate::SimulateRandomSurvey(o);
  Rng rng = MakeRng(o.seed, 1);
  for (storage::Response& r : survey.responses) {
    const auto face = std::find_if(survey.faces.begin(), survey.faces.end(),
                                   [&](const storage::Face& f) { return f.id == r.face_id; });
    const double angle = face->features(0);
    const int band = std::clamp(static_cast<int>((angle + 8.0) / 24.0 * clusters), 0, clusters - 1);
    const double truth = clusters == 1 ? 4.0 : 1.5 + 4.5 * band / (clusters - 1.0);
    const double rated =
        truth + 0.45 * simulate::StandardNormal(rng) + 0.7 * simulate::StandardNormal(rng);
    r.quality = std::clamp<std::int64_t>(std::lround(rated), 1, 7);
  }
  return *simulate::SnapshotOf(survey);
}

// A TrainModel with the default options on ClusterSurvey(state.range(0), state.range(1)).
struct ClusterTraining {
  explicit ClusterTraining(const benchmark::State& state)
      : snapshot(
            ClusterSurvey(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)))) {
    stamp.created_at = "2026-12-24T00:00:00Z";
    stamp.fingerprint = ModelFingerprint(snapshot, options);
  }
  ModelVersion Run(const std::function<bool()>& cancelled = nullptr) const {
    return TrainModel(snapshot, options, stamp, cancelled);
  }
  storage::TrainingSnapshot snapshot;
  TrainModelOptions options;
  ModelStamp stamp;
};

ModelVersion TrainCluster(const benchmark::State& state) { return ClusterTraining(state).Run(); }

void BM_TrainPerception(benchmark::State& state) {
  int k = 0, perception = 0;
  for (auto _ : state) {
    const ModelVersion v = TrainCluster(state);
    if (v.outcome == TrainOutcome::kPublished) {
      k = static_cast<int>(v.model->labels().size());
      perception = v.model->perception() ? 1 : 0;
      if (const char* prefix = std::getenv("SMILED_BENCH_DOCUMENT")) {
        std::ofstream(std::string(prefix) + "-" + std::to_string(state.range(0)) + "-" +
                      std::to_string(state.range(1)) + ".json")
            << v.model->json();
      }
    } else if (v.outcome != TrainOutcome::kInsignificant) {
      state.SkipWithError(v.reason.c_str());
      break;
    }
  }
  state.counters["k"] = k;
  state.counters["perception"] = perception;
}
BENCHMARK(BM_TrainPerception)
    ->Args({2000, 4})
    ->Args({2000, 2})
    ->Args({2000, 1})
    ->Args({500, 4})
    ->Iterations(1)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

// The served trade-off curve (issue 19 §3 at the service: GET /v1/model/tradeoff and
// m = auto): Model::Tradeoff of one level over m = 1..min(positives, 100), the hold-one-out
// curve and the estimated precision per m, on a model trained (untimed) from ClusterSurvey.
// args: faces, clusters, level.
//   build/dev/tests/bench/retrain_bench --benchmark_filter='BM_ServedTradeoff/2000'
// Counters: m_max, auto_m (hold-one-out), auto_m_estimated (0 when unset), holdout_s and
// estimated_s (the two parts of the time).
void BM_ServedTradeoff(benchmark::State& state) {
  const ModelVersion v = TrainCluster(state);
  const int level = static_cast<int>(state.range(2));
  if (v.outcome != TrainOutcome::kPublished ||
      level >= static_cast<int>(v.model->labels().size())) {
    state.SkipWithError("no model with that level");
    return;
  }
  int positives = 0;
  for (const PvlLevelReport& report : v.levels) {
    if (report.level == level) positives = static_cast<int>(report.positives.size());
  }
  const int m_max = std::clamp(positives, 1, Model::kAutoMMax);
  std::shared_ptr<const ModelTradeoff> curve;
  for (auto _ : state) {
    auto result = v.model->Tradeoff(level, 1, m_max, PvlOverrides{}, kDefaultPrecisionFloor);
    if (!result) {
      state.SkipWithError(result.error().ToString().c_str());
      return;
    }
    curve = *result;
  }
  state.counters["m_max"] = m_max;
  state.counters["auto_m"] = curve->holdout.auto_m.value_or(0);
  state.counters["auto_m_estimated"] = curve->auto_m_estimated.value_or(0);
  state.counters["holdout_s"] = curve->holdout.seconds;
  state.counters["estimated_s"] = curve->estimated_seconds;
}
BENCHMARK(BM_ServedTradeoff)
    ->Args({2000, 4, 1})
    ->Args({250, 4, 1})
    ->Iterations(1)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

// A shutdown during a training (issue 13: SIGTERM waited 20-35 s for a retrain at 2,000
// faces): TrainModel on ClusterSurvey is cancelled `cancel_ms` after it started; the time is
// from the cancel to TrainModel's return (manual time). args: faces, clusters, cancel_ms.
//   build/dev/tests/bench/retrain_bench --benchmark_filter='BM_CancelledTrain'
// Counter: cancelled (1 when the run ended kCancelled; 0 when it finished first, and then
// the time is not a cancel latency).
void BM_CancelledTrain(benchmark::State& state) {
  const ClusterTraining training(state);
  int cancelled = 0;
  for (auto _ : state) {
    std::atomic<bool> stop{false};
    std::promise<TrainOutcome> outcome;
    auto done = outcome.get_future();
    std::thread run(
        [&] { outcome.set_value(training.Run([&stop] { return stop.load(); }).outcome); });
    const bool finished_first =
        done.wait_for(std::chrono::milliseconds(state.range(2))) == std::future_status::ready;
    const auto t0 = std::chrono::steady_clock::now();
    stop = true;
    const TrainOutcome o = done.get();
    const auto t1 = std::chrono::steady_clock::now();
    run.join();
    cancelled = !finished_first && o == TrainOutcome::kCancelled ? 1 : 0;
    state.SetIterationTime(std::chrono::duration<double>(t1 - t0).count());
  }
  state.counters["cancelled"] = cancelled;
}
// The worst case of the above: a whole TrainModel on ClusterSurvey whose `cancelled` only
// records when it was asked. Counters: asks, max_gap_ms (the longest time between two asks,
// the start and the end included: a cancel's worst latency), gap_after (the ask that
// started it; 0 = the start).
void BM_CancelGaps(benchmark::State& state) {
  const ClusterTraining training(state);
  std::vector<std::chrono::steady_clock::time_point> asked;
  for (auto _ : state) {
    asked.assign(1, std::chrono::steady_clock::now());
    const ModelVersion v = training.Run([&asked] {
      asked.push_back(std::chrono::steady_clock::now());
      return false;
    });
    asked.push_back(std::chrono::steady_clock::now());
    benchmark::DoNotOptimize(v.outcome);
  }
  double max_gap = 0.0;
  std::size_t after = 0;
  for (std::size_t i = 1; i < asked.size(); ++i) {
    const double gap = std::chrono::duration<double, std::milli>(asked[i] - asked[i - 1]).count();
    if (gap > max_gap) {
      max_gap = gap;
      after = i - 1;
    }
  }
  state.counters["asks"] = static_cast<double>(asked.size() - 2);
  state.counters["max_gap_ms"] = max_gap;
  state.counters["gap_after"] = static_cast<double>(after);
}
BENCHMARK(BM_CancelGaps)->Args({2000, 4})->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

BENCHMARK(BM_CancelledTrain)
    ->Args({2000, 4, 1000})
    ->Args({2000, 4, 5000})
    ->Args({2000, 4, 10000})
    ->Args({2000, 4, 15000})
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond)
    ->UseManualTime();

}  // namespace
}  // namespace smiled::server

BENCHMARK_MAIN();
