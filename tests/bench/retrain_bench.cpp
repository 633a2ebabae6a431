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
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <string>

#include <benchmark/benchmark.h>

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

void BM_TrainPerception(benchmark::State& state) {
  const storage::TrainingSnapshot snapshot =
      ClusterSurvey(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  const TrainModelOptions options;
  ModelStamp stamp;
  stamp.created_at = "2026-12-24T00:00:00Z";
  stamp.fingerprint = ModelFingerprint(snapshot, options);
  int k = 0, perception = 0;
  for (auto _ : state) {
    const ModelVersion v = TrainModel(snapshot, options, stamp);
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

}  // namespace
}  // namespace smiled::server

BENCHMARK_MAIN();
