// server/simulate/fidelity.h — how often generated smiles really are at the level asked
// for, measured on the simulated survey with its own truth function (DESIGN §11, issue 13).
// SIMULATED: the truth is PerceivedHappiness of server/simulate/simulate.h, which no real
// survey has.
//
// A generated point x of level k is "true" when its true rating, ExpectedRating(x) (the mean
// rating the simulated raters give a face at x: the truth on the rating scale that face
// means estimate), lies in the level's interval [b_{k−1}, b_k) (the model's level
// boundaries, half way between neighbouring bins; open-ended at both ends). The share with
// h(x) = PerceivedHappiness(x) itself in the interval is reported too (true_precision_h). For each
// level and each of three settings, `samples` points are drawn with Model::Sample (the same sampler
// the API uses):
//   report      region = pvl at c = 0 (the report's setting, exactly today's points),
//   pvl         region = pvl at c = min_confidence,
//   perception  region = perception at c = min_confidence,
// and reported are the true precision (share of true points), the mean confidence of the
// drawn points, the model's estimated precision {value, se} (Model::Estimate), and the
// variety of the drawn points (DESIGN §4: mean over features of the unbiased sample
// variance, scaled space).
//
// Thread-safety: pure functions of their inputs.
#ifndef SMILED_SERVER_SIMULATE_FIDELITY_H_
#define SMILED_SERVER_SIMULATE_FIDELITY_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "server/model/model.h"
#include "server/model/train_model.h"
#include "server/simulate/simulate.h"
#include "smiled/status.h"

namespace smiled::server::simulate {

struct FidelityOptions {
  std::size_t samples = 2000;  // points drawn per level and setting. Range [2, 1e6].
  std::uint64_t seed = 1;      // Model::Sample seed (the same for every level and setting)
  double min_confidence = kDefaultMinConfidence;  // c of the pvl and perception settings

  Status Validate() const;
};

struct SettingFidelity {
  std::string setting;  // "report", "pvl", "perception"
  Calibration calibration;
  bool empty = false;             // the region is empty (then only `message` is meaningful)
  std::string message;            // why empty / the sampling error; else empty
  std::size_t samples = 0;        // points drawn
  double true_precision = 0.0;    // ExpectedRating in the level's interval
  double true_precision_h = 0.0;  // PerceivedHappiness in the level's interval
  double mean_confidence = 0.0;
  double variety = 0.0;     // of the drawn points
  RegionEstimate estimate;  // Model::Estimate of the same setting
  double acceptance_rate = 0.0;
};

struct LevelFidelity {
  int index = 0;
  std::string label;
  double lower = 0.0;  // the level's interval on the rating scale (±inf at the ends)
  double upper = 0.0;
  std::vector<SettingFidelity> settings;  // report, pvl, perception
};

struct FidelityReport {
  std::int64_t model_version = 0;
  double min_confidence = 0.0;
  std::size_t samples = 0;
  std::vector<LevelFidelity> levels;
};

// Trains a model on `survey` exactly as the trainer would on a store holding it (faces by
// id, each face's aggregate of its responses). Errors: the training's reason when it does
// not publish (kInternal with the outcome).
Result<std::shared_ptr<const Model>> TrainOnSurvey(const SimulatedSurvey& survey,
                                                   const TrainModelOptions& options = {});

// Measures every level of `model` (which must have a perception model) against the truth
// function. Errors: options.Validate(); FailedPrecondition without a perception model.
Result<FidelityReport> MeasureFidelity(const Model& model, const FidelityOptions& options = {});

// A plain-text table of `report` (one line per level and setting), for `smiled simulate
// --fidelity`.
std::string RenderFidelity(const FidelityReport& report);

}  // namespace smiled::server::simulate

#endif  // SMILED_SERVER_SIMULATE_FIDELITY_H_
