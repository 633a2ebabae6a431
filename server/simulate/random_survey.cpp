#include "server/simulate/random_survey.h"

#include <map>
#include <utility>

#include <fmt/format.h>

#include "smiled/random.h"
#include "smiled/stats.h"

namespace smiled::server::simulate {
namespace {
// Random streams, one per purpose.
enum Stream : std::uint64_t { kStimulusStream = 1, kRaterStream = 2, kAnswerStream = 3 };
}  // namespace

Status RandomSurveyOptions::Validate() const {
  if (faces < 1 || faces > 100000) return Status::InvalidArgument("must be 1..100000", "faces");
  if (ratings_per_face < 1 || ratings_per_face > 1000) {
    return Status::InvalidArgument("must be 1..1000", "ratings_per_face");
  }
  if (!std::isfinite(rater_bias_sd) || rater_bias_sd < 0) {
    return Status::InvalidArgument("must be finite and >= 0", "rater_bias_sd");
  }
  if (!std::isfinite(noise_sd) || noise_sd < 0) {
    return Status::InvalidArgument("must be finite and >= 0", "noise_sd");
  }
  return Status::Ok();
}

Result<SimulatedSurvey> SimulateRandomSurvey(const RandomSurveyOptions& o) {
  if (Status s = o.Validate(); !s.ok()) return Unexpected(s);
  Rng stimulus_rng = MakeRng(o.seed, kStimulusStream);
  Rng rater_rng = MakeRng(o.seed, kRaterStream);
  Rng answer_rng = MakeRng(o.seed, kAnswerStream);
  SimulatedSurvey out;
  out.faces.reserve(static_cast<std::size_t>(o.faces));
  out.responses.reserve(static_cast<std::size_t>(o.faces * o.ratings_per_face));
  std::int64_t rater = 0;
  for (std::int64_t i = 0; i < o.faces; ++i) {
    storage::Face f;
    f.id = fmt::format("r{:06}", i);
    const double angle = UniformReal(stimulus_rng, -8.0, 16.0);
    const double extension = UniformReal(stimulus_rng, 0.34, 0.52);
    const double dental = UniformReal(stimulus_rng, 0.0, 0.24);
    f.features = FeatureVector(angle, extension, dental);
    f.label = fmt::format("random stimulus {} (simulated)", i);
    const double h = PerceivedHappiness(f.features);
    for (std::int64_t k = 0; k < o.ratings_per_face; ++k) {
      const double bias = o.rater_bias_sd * StandardNormal(rater_rng);
      const double scale = UniformReal(rater_rng, 0.7, 1.3);
      storage::Response r;
      r.id = fmt::format("sim-{}-{}-{}", o.seed, f.id, k);
      r.face_id = f.id;
      r.participant_id = fmt::format("sim-r{:06}", ++rater);
      r.quality = SimulatedQuality(h, bias, scale, o.noise_sd, answer_rng);
      r.intent = r.quality >= 5 ? "happy" : "neutral";
      r.created_at = "2026-03-02T09:00:00Z";
      out.responses.push_back(std::move(r));
    }
    out.happiness.push_back(h);
    out.faces.push_back(std::move(f));
  }
  return out;
}

Result<storage::TrainingSnapshot> SnapshotOf(const SimulatedSurvey& survey) {
  std::map<std::string, Aggregate> aggregates;
  for (const storage::Response& r : survey.responses) {
    if (Status s = aggregates[r.face_id].Add(static_cast<double>(r.quality)); !s.ok()) {
      return Unexpected(s);
    }
  }
  std::map<std::string, storage::FaceWithAggregate> faces;  // ordered by id, as the store
  for (const storage::Face& f : survey.faces) faces[f.id].face = f;
  storage::TrainingSnapshot snapshot;
  for (auto& [id, f] : faces) {
    const Aggregate& a = aggregates[id];
    f.aggregate.n = a.n();
    f.aggregate.mean = a.mean();
    f.aggregate.m2 = a.m2();
    snapshot.faces.push_back(std::move(f));
  }
  snapshot.responses = static_cast<std::int64_t>(survey.responses.size());
  snapshot.fingerprint = "simulated";
  return snapshot;
}

}  // namespace smiled::server::simulate
