// server/simulate/survey_loop.h — the whole survey loop in-process, on the simulator
// (`smiled simulate --policy sweep|adaptive`, DESIGN §12). SIMULATED: raters are the
// simulator's (simulate.h), the truth its PerceivedHappiness.
//
// A scratch store starts with the 64 sweep faces and no responses. Participants sim-p0001,
// … arrive one after another; each has a bias b ~ N(0, rater_bias_sd²), a noise scale
// s ~ U(0.7, 1.3) and rates 8..14 faces, each the one GET /v1/survey/next would hand out
// under `policy` (AdaptiveSurveyNext, count = 1; sweep: no model, the least-rated face),
// answering SimulatedQuality(PerceivedHappiness(face)). Every `retrain_every` responses the
// model is retrained from the store exactly as the trainer does (TrainModel on the store's
// snapshot, default options) and, when it publishes, served to the next picks. At each
// checkpoint (the model is retrained there first) the served model's fidelity is measured
// (fidelity.h: true precision of the default calibrated call, region = pvl at c = 0.9).
// Deterministic per options.
//
// Thread-safety: a pure function of its options (its own store).
#ifndef SMILED_SERVER_SIMULATE_SURVEY_LOOP_H_
#define SMILED_SERVER_SIMULATE_SURVEY_LOOP_H_

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "server/simulate/fidelity.h"
#include "server/survey/adaptive_survey.h"
#include "smiled/status.h"

namespace smiled::server::simulate {

struct SurveyLoopOptions {
  std::string policy = "adaptive";  // sweep | adaptive
  std::int64_t responses = 4000;
  std::int64_t retrain_every = 500;       // K
  std::vector<std::int64_t> checkpoints;  // empty: every 1000 and the end
  std::uint64_t seed = 17002;
  double rater_bias_sd = 0.45;
  double noise_sd = 0.7;
  AdaptiveSurveyOptions adaptive;
  FidelityOptions fidelity;
  TrainModelOptions training;
  std::string db_path;  // the scratch database (its directory must exist); required

  // InvalidArgument naming the field.
  Status Validate() const;
};

struct SurveyLoopCheckpoint {
  std::int64_t responses = 0;
  std::int64_t faces = 0;
  std::int64_t adaptive_faces = 0;
  std::int64_t adaptive_responses = 0;  // ratings of adaptive faces
  std::int64_t model_version = 0;       // 0: no model yet
  std::optional<FidelityReport> fidelity;
  std::string note;  // why there is no fidelity (no model, no perception model, ...)
};

// Runs the loop; `on_checkpoint` (optional) sees each checkpoint as it is reached.
// Errors: options.Validate(); the store's.
Result<std::vector<SurveyLoopCheckpoint>> RunSurveyLoop(
    const SurveyLoopOptions& options,
    const std::function<void(const SurveyLoopCheckpoint&)>& on_checkpoint = nullptr);

// One checkpoint as text: a header line, then per level the default call's true
// precision, variety and mean confidence.
std::string RenderCheckpoint(const std::string& policy, const SurveyLoopCheckpoint& checkpoint);

}  // namespace smiled::server::simulate

#endif  // SMILED_SERVER_SIMULATE_SURVEY_LOOP_H_
