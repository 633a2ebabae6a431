// server/simulate/simulate.h — a deterministic simulated survey: the demo data of
// `smiled simulate` and `smiled serve --demo` (issue 6). SIMULATED, NOT REAL DATA: every
// face label says "(simulated)" and every participant id is "sim-pNNNN".
//
// Stimuli: the default 4×4×4 sweep of DESIGN §2, face i = 16·a + 4·e + d (0-based indices
// into angle {−8, 0, 8, 16}°, extension {0.34, 0.40, 0.46, 0.52}, dental show
// {0, 0.08, 0.16, 0.24}), ids "f000".."f063", labels "sweep A-E-D (simulated)" with
// 1-based A, E, D (so "sweep 3-3-2" is angle 8°, extension 0.46, dental 0.08).
//
// Perception model (PerceivedHappiness), the "sweet spot" of a smile on the 1..7 scale:
//   A(angle) = 1 − ((angle − 18°) / 26°)²          rises with the corner angle up to 18°
//   E(ext)   = 1 − ((ext − 0.48) / 0.18)²          rises with extension up to 0.48 IPD
//   D(dent)  = 1 − ((dent − 0.10) / 0.16)²         moderate dental show (0.10 IPD) is best
//   h = 1.4 + 2.6·A + 1.2·E + 0.9·D + 0.6·max(A,0)·max(E,0), clamped to [1, 7]
// A rater r answering face f perceives p = h(f) + b_r + s_r·ε, with a per-rater bias
// b_r ~ N(0, rater_bias_sd²), a per-rater noise scale s_r ~ U(0.7, 1.3) and
// ε ~ N(0, noise_sd²); the quality is round(p) clamped to 1..7. On `polarizing_faces`
// faces (the ones whose h is closest to 4, ties by id) raters disagree: p = h ± 2 (a fair
// coin per answer) + the rater's noise, which gives those faces a large spread, so the
// trainer's se-outlier exclusion has something to find. The intent is drawn from weights
// that depend on p and the dental show (high p: mostly happy; middle: neutral; low: sad,
// angry, disgusted; teeth without a smile: fearful, surprised), see IntentWeights in
// simulate.cpp.
//
// Survey process: participant i (sim-p0001..) rates between 8 and 14 distinct faces
// (counts adjusted so the total is exactly `responses`), each time the least-rated face
// they have not rated (ties broken at random), as GET /v1/survey/next would hand out.
// Sessions start 5 minutes apart from `start` (plus up to 4 minutes), answers 15–45 s
// apart; created_at is RFC 3339 UTC ("2026-03-02T09:00:00Z"); ids are UUIDv4 made from
// the seeded Rng. Every random draw comes from smiled::MakeRng(seed, stream), one stream
// per purpose, so the same options give the same survey, byte for byte.
//
// Thread-safety: pure functions; SeedIfEmpty uses the Store's own thread-safety.
#ifndef SMILED_SERVER_SIMULATE_SIMULATE_H_
#define SMILED_SERVER_SIMULATE_SIMULATE_H_

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "server/storage/store.h"
#include "server/storage/types.h"
#include "smiled/random.h"
#include "smiled/status.h"

namespace smiled::server::simulate {

struct SimulationOptions {
  std::uint64_t seed = 17002;  // the report's number, TR 17-002
  std::int64_t participants = 900;
  std::int64_t responses = 10000;  // exactly this many; 8..14 per participant on average
  std::int64_t polarizing_faces = 4;
  double rater_bias_sd = 0.45;  // quality points
  double noise_sd = 0.7;        // quality points
  // Seconds since the Unix epoch of the first session (default 2026-03-02T09:00:00Z).
  std::int64_t start_unix_seconds = 1772442000;

  // Errors (kInvalidArgument, naming the field): participants < 1; responses < 1 or more
  // than participants·64 (everyone rating every face); polarizing_faces outside 0..64;
  // negative or non-finite sds.
  Status Validate() const;
};

struct SimulatedSurvey {
  std::vector<storage::Face> faces;          // f000..f063, sweep order
  std::vector<storage::Response> responses;  // in answer order (participant, then time)
  std::vector<double> happiness;             // PerceivedHappiness of each face (same order)
  std::vector<std::string> polarizing;       // ids of the large-spread faces, sorted
};

// The 64 stimuli of DESIGN §2's default sweep, as described above (no timestamps).
std::vector<storage::Face> DefaultStimulusSweep();

// The perception model h(face) on the 1..7 scale (see the top of this file).
double PerceivedHappiness(const FeatureVector& features);

// The expected quality rating of a (non-polarizing) face under `options`: the mean over
// raters and answers of round(h + b + s·ε) clamped to 1..7, with h = PerceivedHappiness,
// b ~ N(0, rater_bias_sd²), s ~ U(0.7, 1.3), ε ~ N(0, noise_sd²). This is what a face's
// mean rating estimates, so it is the truth on the rating scale (rounding and the clamp at
// 1 and 7 move it away from h near the ends). Computed in closed form for each s (normal
// cdfs at the rounding points) and by 64-point midpoint quadrature over s.
double ExpectedRating(const FeatureVector& features, const SimulationOptions& options = {});

// One simulated answer (a non-polarizing face): round(h + bias + scale·noise_sd·ε) clamped
// to 1..7, ε ~ N(0, 1) drawn from `rng` (the survey loop's raters, survey_loop.h).
std::int64_t SimulatedQuality(double h, double bias, double scale, double noise_sd, Rng& rng);
// A standard normal draw by Box–Muller (no std:: distributions: the same on every platform).
double StandardNormal(Rng& rng);

// Runs the simulated survey. Errors: options.Validate().
Result<SimulatedSurvey> Simulate(const SimulationOptions& options = {});

// The output of `smiled simulate`, one JSON document:
//   {"simulated": true, "description": "...", "seed": 17002,
//    "faces": [{"id": "f000", "label": "sweep 1-1-1 (simulated)",
//               "features": {"lip_corner_angle": -8.0, "lip_corner_extension": 0.34,
//                            "dental_show": 0.0}}, ...],
//    "responses": [{"id": "…uuid…", "face_id": "f000", "participant_id": "sim-p0001",
//                   "quality": 3, "intent": "neutral",
//                   "created_at": "2026-03-02T09:00:31Z"}, ...]}
// Each face minus its "id" is a `PUT /v1/faces/{id}` body; {"responses": [...]} (whole or
// in slices) is a `POST /v1/responses` body. indent < 0: compact; else pretty-printed.
std::string RenderSurveyJson(const SimulatedSurvey& survey, std::uint64_t seed, int indent = -1);
// `PUT /v1/faces/{id}` body of one face: {"features": {...}, "label": "..."}.
std::string RenderFaceBody(const storage::Face& face);
// `POST /v1/responses` body: {"responses": [...]}.
std::string RenderResponsesBody(std::span<const storage::Response> responses);

struct SeedReport {
  bool seeded = false;
  std::int64_t faces = 0;       // faces upserted
  std::int64_t accepted = 0;    // responses stored
  std::int64_t duplicates = 0;  // responses already there
  std::string reason;           // why nothing was seeded (when !seeded)
};

// `serve --demo`: if the store holds no responses and no face outside the simulation,
// upserts the simulated faces, then stores all simulated responses in one all-or-nothing
// batch; otherwise leaves the store alone and says why (seeded = false). Re-running after
// a crash between the two steps completes the seed (the simulation is deterministic).
// Errors: the store's (storage faults).
Result<SeedReport> SeedIfEmpty(storage::Store& store, const SimulatedSurvey& survey);

// What SeedSweep did.
struct SweepReport {
  int created = 0;  // sweep faces added
  int kept = 0;     // sweep ids already stored, left exactly as they were
};
// Seeds the built-in survey (DESIGN §2: the 4×4×4 sweep of DefaultStimulusSweep) into a
// production database, with no responses: adds each sweep face whose id the store lacks,
// labelled "sweep a-e-d" (without "(simulated)"). Faces already stored are never changed,
// so running it again, or on a database with an admin's own faces, is harmless.
// Errors: the store's (storage faults).
Result<SweepReport> SeedSweep(storage::Store& store);

}  // namespace smiled::server::simulate

#endif  // SMILED_SERVER_SIMULATE_SIMULATE_H_
