// server/survey/adaptive_survey.h — GET /v1/survey/next under --survey-policy adaptive
// (DESIGN §12): for one participant, the faces where one more rating teaches the
// perception model most, existing ones or new stimuli the service creates.
//
// The rule (smiled/acquisition.h): a(x) at every face the participant has not rated, as
// a(x)/(n + 1), and at `candidates` points uniform in the stimulus box (the served model's
// scaling box, so new stimuli are always inside it), as a(x). The best is handed out; a
// winning new point is created as a face "adaptive-<hex>" labelled "adaptive (model vN)",
// pending until rated --min-responses times like any face, through
// Store::CreateAdaptiveFace, which checks the minimum distance to every stored face and the
// bound on adaptive faces inside its write transaction (two tablets never create two faces
// at one spot; the loser is handed the winner's face when it has not rated it).
//
// Safeguards:
//   - pick number j of a participant (j = its stored responses + the position in this
//     request's list) stays on the sweep when IsSweepPick(j, sweep_share, o(participant)):
//     the least-rated non-adaptive face it has not rated. Exactly that share of every
//     participant's picks, spread evenly;
//   - at most `max_faces` adaptive faces, each at least `min_distance` (box units: the
//     stimulus box mapped to the unit cube) from every other face;
//   - at most `faces_per_model` of them created while one model version is served (counted
//     by their label "adaptive (model vN)", in the store's write transaction as the other
//     bounds): the next stimuli wait for a model that has learned from the last ones;
//   - deterministic per (model version, participant, responses stored): the candidate points
//     are drawn from a seed of those three, so a replayed request gives the same faces (a
//     face it created the first time is then found at its spot and handed out again);
//   - a lease holder's own unrated faces (SurveyHandouts::Held::mine) come first, as under
//     the sweep: a tablet asking again gets its faces again even when other participants'
//     ratings changed the values (or a face it was handed took a spot) meanwhile, and its
//     answer stays a function of the same three plus what it holds;
//   - without a served model with a perception model, the sweep's order (the same faces as
//     --survey-policy sweep).
//
// Measured (tests/bench/adaptive_bench.sh: seeds 1–3, retrain every 500, fidelity samples
// 1,000; true precision / variety of the default call, means over the seeds):
//   * without the pace, all 64 stimuli were created within the first ~1,000 responses after
//     the first model, where that early model was unsure; at 4,000 responses the variety was
//     about half the sweep's, None's true precision 0.86–0.97 on two seeds, High empty on one;
//   * with faces_per_model = 8 (56 stimuli by 4,000 responses, model v8; 64 by 8,000), at
//     4,000 responses against the sweep at 10,000:
//       None 0.997/0.052 vs 0.996/0.045, Low 0.997/0.066 vs 1.000/0.040,
//       Medium 1.000/0.040 vs 0.999/0.049, High 1.000/0.046 vs 1.000/0.039;
//     better variety at three levels, not yet at least as good at every level. High's PVL
//     region is fragile: empty at 2,000 responses on seed 3 and at 8,000 on seed 2 (its few
//     positives out-voted by nearby boundary stimuli of other bins);
//   * keeping the stimuli out of the bins and PVL (the GP alone sees them), with the pace,
//     was tried and is worse: None's precision 0.89–0.93 at 1,000–4,000 responses.
// Thread-safety: a pure function of its arguments, using the Store's own thread-safety.
#ifndef SMILED_SERVER_SURVEY_ADAPTIVE_SURVEY_H_
#define SMILED_SERVER_SURVEY_ADAPTIVE_SURVEY_H_

#include <cstdint>
#include <set>
#include <string>
#include <vector>

#include "server/config.h"
#include "server/model/model.h"
#include "server/storage/store.h"
#include "server/survey/survey_handouts.h"
#include "smiled/acquisition.h"
#include "smiled/status.h"

namespace smiled::server {

struct AdaptiveSurveyOptions {
  double sweep_share = 0.2;
  std::int64_t max_faces = 64;
  std::int64_t faces_per_model = 8;  // new stimuli while one model version is served
  double min_distance = 0.08;
  AcquisitionRule rule = AcquisitionRule::kMisclassification;
  int candidates = 512;

  // From --survey-sweep-share, --adaptive-*; errors name the flag.
  static Result<AdaptiveSurveyOptions> FromConfig(const ServeConfig& config);
};

enum class SurveyPickKind {
  kSweep,     // the sweep's least-rated face (the kept share, or no model yet)
  kExisting,  // an existing face chosen by the acquisition
  kCreated,   // a new stimulus created for this pick
};
std::string_view SurveyPickKindName(SurveyPickKind kind);  // "sweep", "existing", "created"

struct SurveyPick {
  storage::FaceWithAggregate face;
  SurveyPickKind kind = SurveyPickKind::kSweep;
  double value = 0.0;  // the rating value the pick had (0 for sweep picks)
};

// The distance of two raw points in box units of `scaling`'s box (a feature whose box is
// flat counts 0).
double BoxDistance(const Scaling& scaling, const FeatureVector& a, const FeatureVector& b);

// Up to `count` distinct faces `participant_id` has not rated and that are not in
// `held.elsewhere` (faces out with another hand-out of the participant, survey_handouts.h);
// fewer when fewer are left and no more may be created. The faces of `held.mine` (the
// holder's own, in the order they were handed out) that the participant has not rated come
// first, as under the sweep; then the picks above. `model` may be null (then the sweep's
// order, Store::SurveyNextFor with `held.mine` first). `remaining` (if not null): the faces
// the participant has not rated, those created for this answer included. Errors: the store's.
Result<std::vector<SurveyPick>> AdaptiveSurveyNext(storage::Store& store, const Model* model,
                                                   const AdaptiveSurveyOptions& options,
                                                   const std::string& participant_id, int count,
                                                   const SurveyHandouts::Held& held = {},
                                                   std::int64_t* remaining = nullptr);

}  // namespace smiled::server

#endif  // SMILED_SERVER_SURVEY_ADAPTIVE_SURVEY_H_
