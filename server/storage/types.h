// server/storage/types.h — the plain data that goes in and out of the Store.
//
// No JSON, no HTTP: routes map these to and from their wire shapes (DESIGN §6). Model
// and rig payloads are opaque strings that storage keeps as given.
//
// Thread-safety: plain values.
#ifndef SMILED_SERVER_STORAGE_TYPES_H_
#define SMILED_SERVER_STORAGE_TYPES_H_

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "smiled/features.h"
#include "smiled/stats.h"
#include "smiled/status.h"

namespace smiled::server::storage {

// A stimulus as stored. created_at/updated_at are set by the store (RFC 3339 UTC) and
// ignored on input.
struct Face {
  std::string id;
  std::string label;
  // A point of facial space (DESIGN §2) in degrees / IPD units, smiled::kFeatureNames order.
  FeatureVector features = FeatureVector::Zero();
  std::string created_at;
  std::string updated_at;
};

// The running aggregate of one face's quality scores, as stored: Welford's moments
// (n, mean, m2; variance = m2 / (n - 1)), the exact integer sums, and intent counts.
// ToAggregate() gives core's smiled::Aggregate (smiled/stats.h) for the trainer.
struct QualityAggregate {
  std::int64_t n = 0;
  double mean = 0.0;
  double m2 = 0.0;
  std::int64_t sum_quality = 0;                 // exact
  std::int64_t sum_quality_sq = 0;              // exact
  std::map<std::string, std::int64_t> intents;  // intent -> count (only those seen)

  // Sample variance (n - 1 denominator); 0 when n < 2.
  double variance() const { return n >= 2 ? m2 / static_cast<double>(n - 1) : 0.0; }
  double sd() const { return std::sqrt(variance()); }
  // Standard error of the mean, sd / sqrt(n); 0 when n < 2.
  double se() const { return n >= 2 ? sd() / std::sqrt(static_cast<double>(n)) : 0.0; }
  // The moments as core's aggregate. Errors: as smiled::Aggregate::FromMoments (a corrupt
  // row: negative n or m2, non-finite values).
  Result<Aggregate> ToAggregate() const { return Aggregate::FromMoments(n, mean, m2); }

  // The mean and m2 of n scores from their exact sums S and SS (issue 19). Running
  // (Welford, Chan et al.) moments depend on the order the responses arrived in, so two
  // stores holding the same responses (a primary restored from a backup, a replay in
  // another order) could train on means that differ in the last bit and cut the bins
  // differently. From the integer sums they are a function of the responses alone: mean =
  // S / n and m2 = (n SS - S^2) / n, with the numerator exact in 128 bits. n <= 0: {0, 0}.
  static std::pair<double, double> MomentsFromSums(std::int64_t n, std::int64_t sum,
                                                   std::int64_t sum_sq) {
    if (n <= 0) return {0.0, 0.0};
    __extension__ typedef __int128 Int128;  // GCC and Clang; n SS needs more than 64 bits
    const Int128 numerator = static_cast<Int128>(n) * sum_sq - static_cast<Int128>(sum) * sum;
    const double dn = static_cast<double>(n);
    return {static_cast<double>(sum) / dn, static_cast<double>(numerator) / dn};
  }
};

// A face with its aggregate, as listed by the store and read by the trainer.
struct FaceWithAggregate {
  Face face;
  QualityAggregate aggregate;
};

// One survey answer. received_at is set by the store and ignored on input; the other
// fields are compared for idempotency (same id + same content = duplicate; created_at is
// compared as an instant, so "…T11:15:00+01:00" replays "…T10:15:00Z").
struct Response {
  std::string id;  // client-made UUID; the store keeps it in lower case
  std::string face_id;
  std::string participant_id;
  std::int64_t quality = 0;
  std::string intent;
  std::string created_at;   // RFC 3339, as the client sent it
  std::string received_at;  // set by the store
  // How long the face was shown before this rating, in ms (issue 18); nullopt = not sent.
  std::optional<std::int64_t> shown_ms;
};

struct InsertResponsesResult {
  std::int64_t accepted = 0;    // newly stored
  std::int64_t duplicates = 0;  // already stored with the same content (replays)
};

// A batch item whose id is stored (or earlier in the batch) with other content.
struct ResponseConflict {
  std::size_t index = 0;  // position in the batch
  std::string id;         // canonical (lower-case) id
  std::string differs;    // the fields that differ, e.g. "quality, shown_ms"
  // The item of this batch that carries the id first, when the id was not stored before
  // the batch (nothing of a conflicting batch is stored, so that item is not stored either).
  std::optional<std::size_t> earlier;
  // Not empty: the item is a second rating (issue 15), a new id for a (participant_id,
  // face_id) that already has the response `rated_by` (stored, or the item `earlier` of this
  // batch); `differs` is then empty.
  std::string rated_by;
};

struct UpsertFacesResult {
  std::int64_t created = 0;
  std::int64_t updated = 0;  // existed; label/features replaced (possibly unchanged)
};

// The stimuli the adaptive survey creates (DESIGN §12) are ordinary faces whose label is
// "adaptive" or starts with "adaptive " (e.g. "adaptive (model v7)").
inline bool IsAdaptiveLabel(const std::string& label) {
  return label == "adaptive" || label.rfind("adaptive ", 0) == 0;
}

// What the adaptive survey reads for one participant, in one snapshot.
struct SurveyCandidates {
  std::vector<FaceWithAggregate> faces;  // every face, ordered by id
  // Indices into `faces` of those the participant has not rated, least-rated first (ties:
  // smallest id): the order of Store::SurveyNextFaces.
  std::vector<std::size_t> unrated;
  std::int64_t rated = 0;  // responses stored for the participant
};

// Store::SurveyNextFor: the faces of one hand-out and how many faces the participant has
// not rated yet (handed out or not).
struct SurveyNextResult {
  std::vector<FaceWithAggregate> faces;
  std::int64_t remaining = 0;
};

// Store::CreateAdaptiveFace: `face` is created unless a stored face lies closer than
// `min_distance` (by `distance`), `max_faces` adaptive faces exist already, or (when
// `max_same_label` > 0) that many faces with face.label do (the pace of one model version).
struct AdaptiveFaceRequest {
  Face face;
  double min_distance = 0.0;
  std::int64_t max_faces = 0;
  std::int64_t max_same_label = 0;
  std::function<double(const FeatureVector&, const FeatureVector&)> distance;
};
struct AdaptiveFaceResult {
  bool created = false;
  // The face created, or else the nearest stored face when it is within min_distance;
  // empty when a bound (adaptive faces, or faces with the label) was reached.
  std::string id;
  std::int64_t adaptive_faces = 0;  // adaptive faces stored after the call
  std::int64_t same_label = 0;      // faces with the request's label stored after the call
};

struct Counts {
  std::int64_t faces = 0;
  std::int64_t responses = 0;
};

// What the trainer needs, read in one consistent snapshot: every face with its
// aggregate (no raw responses), the totals and the fingerprint of exactly this data.
struct TrainingSnapshot {
  std::vector<FaceWithAggregate> faces;  // ordered by face id
  std::int64_t responses = 0;
  std::string fingerprint;  // equal fingerprints <=> equal trainer input
};

// A persisted model version; json is the trainer's document, opaque to storage.
struct ModelRecord {
  std::int64_t version = 0;  // 0 on save = assign the next version
  std::string created_at;    // empty on save = now
  std::string fingerprint;   // of the data the model was trained on
  std::string json;
};

// A model version without its document (for listings).
struct ModelInfo {
  std::int64_t version = 0;
  std::string created_at;
  std::string fingerprint;
  std::int64_t json_bytes = 0;
};

// A registered rig; data is the payload as given (compact JSON text or GLB bytes).
struct Rig {
  std::string id;
  std::string name;
  std::string format;  // e.g. "compact-json", "glb"
  std::string data;
  std::string created_at;  // empty on put = now
};

// The GLB a rig was registered from and the mesh it was read from (format=gltf answers).
struct RigAsset {
  std::string rig_id;
  std::int64_t mesh = 0;
  std::string glb;
};

// A rig without its payload (for listings).
struct RigInfo {
  std::string id;
  std::string name;
  std::string format;
  std::string created_at;
  std::int64_t data_bytes = 0;
};

}  // namespace smiled::server::storage

#endif  // SMILED_SERVER_STORAGE_TYPES_H_
