// server/simulate/random_survey.h — simulated surveys of any size (issue 19 §2: the default
// m at 32..5,000 faces). SIMULATED, NOT REAL DATA: labels say "(simulated)", participants
// are "sim-rNNNNNN".
//
// Stimuli: `faces` points drawn uniformly from the box of DESIGN §2's default sweep (angle
// −8..16°, extension 0.34..0.52, dental show 0..0.24), ids "r000000", "r000001", ... (id
// order = draw order). Each face is rated `ratings_per_face` times, each time by a new rater
// of simulate.h's kind: bias b ~ N(0, rater_bias_sd²), noise scale s ~ U(0.7, 1.3), quality
// SimulatedQuality(PerceivedHappiness(face), b, s, noise_sd); intent "happy" when the
// quality is 5 or more, else "neutral" (the trainer does not read intents). No polarizing
// faces. Deterministic per options (every draw from smiled::MakeRng(seed, stream)).
//
// Thread-safety: pure functions.
#ifndef SMILED_SERVER_SIMULATE_RANDOM_SURVEY_H_
#define SMILED_SERVER_SIMULATE_RANDOM_SURVEY_H_

#include <cstdint>

#include "server/simulate/simulate.h"
#include "server/storage/types.h"
#include "smiled/status.h"

namespace smiled::server::simulate {

struct RandomSurveyOptions {
  std::int64_t faces = 2000;          // [1, 100000]
  std::int64_t ratings_per_face = 8;  // [1, 1000]
  std::uint64_t seed = 17002;
  double rater_bias_sd = 0.45;  // quality points
  double noise_sd = 0.7;        // quality points

  // InvalidArgument naming the field.
  Status Validate() const;
};

// The survey (faces, responses in face order, happiness per face; no polarizing faces).
// Errors: options.Validate().
Result<SimulatedSurvey> SimulateRandomSurvey(const RandomSurveyOptions& options = {});

// What the trainer would read from a store holding `survey`: faces by id with the
// aggregates of their responses. Errors: a quality the aggregate refuses (none from
// SimulateRandomSurvey).
Result<storage::TrainingSnapshot> SnapshotOf(const SimulatedSurvey& survey);

}  // namespace smiled::server::simulate

#endif  // SMILED_SERVER_SIMULATE_RANDOM_SURVEY_H_
