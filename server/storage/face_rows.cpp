// Faces and their aggregates: reads, upserts and the training fingerprint (store_jobs.h).
#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <set>
#include <tuple>

#include <fmt/format.h>

#include "server/storage/store_jobs.h"

namespace smiled::server::storage::jobs {

namespace {

// FNV-1a, 64 bit: the data fingerprint's hash (change detection, not security).
class Fnv1a {
 public:
  void Bytes(std::string_view s) {
    for (unsigned char ch : s) {
      h_ ^= ch;
      h_ *= 0x100000001b3ULL;
    }
    Int(static_cast<std::int64_t>(s.size()));  // length-delimited
  }
  void Int(std::int64_t v) {
    auto u = static_cast<std::uint64_t>(v);
    for (int i = 0; i < 8; ++i) {
      h_ ^= (u >> (8 * i)) & 0xff;
      h_ *= 0x100000001b3ULL;
    }
  }
  void Double(double d) { Int(std::bit_cast<std::int64_t>(d)); }
  std::uint64_t value() const { return h_; }

 private:
  std::uint64_t h_ = 0xcbf29ce484222325ULL;
};

// The feature columns of `faces`, in smiled::kFeatureNames order (columns 2..4 below).
constexpr std::string_view kSelectFaces =
    "SELECT f.id, f.label, f.lip_corner_angle, f.lip_corner_extension, f.dental_show, "
    "f.created_at, f.updated_at, COALESCE(a.n, 0), COALESCE(a.mean, 0), COALESCE(a.m2, 0), "
    "COALESCE(a.sum_quality, 0), COALESCE(a.sum_quality_sq, 0) "
    "FROM faces f LEFT JOIN face_aggregates a ON a.face_id = f.id ";
constexpr int kFirstFeatureColumn = 2;

FaceWithAggregate FaceFromRow(const Statement& s) {
  FaceWithAggregate f;
  f.face.id = s.ColumnText(0);
  f.face.label = s.ColumnText(1);
  for (int k = 0; k < kNumFeatures; ++k)
    f.face.features[k] = s.ColumnDouble(kFirstFeatureColumn + k);
  f.face.created_at = s.ColumnText(5);
  f.face.updated_at = s.ColumnText(6);
  f.aggregate.n = s.ColumnInt(7);
  f.aggregate.sum_quality = s.ColumnInt(10);
  f.aggregate.sum_quality_sq = s.ColumnInt(11);
  // The moments of the exact sums, not the stored running ones (QualityAggregate::
  // MomentsFromSums): the same responses give the same means in any arrival order. A row
  // whose stored moments are corrupt (m2 < 0, NaN) is still refused by ToAggregate.
  f.aggregate.mean = s.ColumnDouble(8);
  f.aggregate.m2 = s.ColumnDouble(9);
  if (f.aggregate.n > 0 && std::isfinite(f.aggregate.mean) && f.aggregate.m2 >= 0.0) {
    std::tie(f.aggregate.mean, f.aggregate.m2) = QualityAggregate::MomentsFromSums(
        f.aggregate.n, f.aggregate.sum_quality, f.aggregate.sum_quality_sq);
  }
  return f;
}

Result<std::int64_t> TotalResponses(Connection& c) {
  // Every response belongs to exactly one face and bumps its aggregate in the same
  // transaction, so the sum of n is the response count, in O(faces).
  return c.QueryInt("SELECT COALESCE(SUM(n), 0) FROM face_aggregates");
}

Result<bool> FaceExists(Connection& c, const std::string& id) {
  auto s = c.Prepare("SELECT 1 FROM faces WHERE id = ?1");
  if (!s) return Unexpected(s.error());
  (*s)->Bind(1, id);
  auto row = (*s)->Step();
  if (!row) return Unexpected(row.error());
  return *row;
}

// The path of the first non-finite feature of `f` ("faces[i].features.dental_show"), or "".
std::string NonFiniteFeature(const Face& f, const std::string& field) {
  for (int k = 0; k < kNumFeatures; ++k) {
    if (!std::isfinite(f.features[k])) {
      return fmt::format("{}.features.{}", field, kFeatureNames[static_cast<std::size_t>(k)]);
    }
  }
  return {};
}

Status UpsertFace(Connection& c, const Face& f, const std::string& now) {
  auto s = c.Prepare(
      "INSERT INTO faces (id, label, lip_corner_angle, lip_corner_extension, dental_show, "
      "created_at, updated_at) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?6) ON CONFLICT (id) DO "
      "UPDATE SET label = excluded.label, lip_corner_angle = excluded.lip_corner_angle, "
      "lip_corner_extension = excluded.lip_corner_extension, dental_show = "
      "excluded.dental_show, updated_at = excluded.updated_at");
  if (!s) return s.error();
  (*s)->Bind(1, f.id).Bind(2, f.label);
  for (int k = 0; k < kNumFeatures; ++k) (*s)->Bind(3 + k, f.features[k]);
  (*s)->Bind(6, now);
  if (Status st = (*s)->Run(); !st.ok()) return st;
  auto a = c.Prepare("INSERT OR IGNORE INTO face_aggregates (face_id) VALUES (?1)");
  if (!a) return a.error();
  (*a)->Bind(1, f.id);
  return (*a)->Run();
}

}  // namespace

Status ExecCached(Connection& c, std::string_view sql) {
  auto stmt = c.Prepare(sql);
  if (!stmt) return stmt.error();
  return (*stmt)->Run();
}

// Welford's floating-point moments depend on insertion order; the integer sums do not,
// so the fingerprint hashes ids, features, n and the exact sums.
std::string Fingerprint(const std::vector<FaceWithAggregate>& faces, std::int64_t responses) {
  Fnv1a h;
  h.Int(static_cast<std::int64_t>(faces.size()));
  for (const auto& f : faces) {
    h.Bytes(f.face.id);
    for (int k = 0; k < kNumFeatures; ++k) h.Double(f.face.features[k]);
    h.Int(f.aggregate.n);
    h.Int(f.aggregate.sum_quality);
    h.Int(f.aggregate.sum_quality_sq);
  }
  return fmt::format("v1-r{}-{:016x}", responses, h.value());
}

Result<std::vector<FaceWithAggregate>> LoadFaces(Connection& c) {
  std::vector<FaceWithAggregate> faces;
  {
    auto s = c.Prepare(std::string(kSelectFaces) + "ORDER BY f.id");
    if (!s) return Unexpected(s.error());
    for (;;) {
      auto row = (*s)->Step();
      if (!row) return Unexpected(row.error());
      if (!*row) break;
      faces.push_back(FaceFromRow(**s));
    }
  }
  auto s = c.Prepare("SELECT face_id, intent, n FROM face_intents ORDER BY face_id, intent");
  if (!s) return Unexpected(s.error());
  std::size_t j = 0;
  for (;;) {
    auto row = (*s)->Step();
    if (!row) return Unexpected(row.error());
    if (!*row) break;
    const std::string face_id = (*s)->ColumnText(0);
    while (j < faces.size() && faces[j].face.id < face_id) ++j;
    if (j < faces.size() && faces[j].face.id == face_id) {
      faces[j].aggregate.intents[(*s)->ColumnText(1)] = (*s)->ColumnInt(2);
    }
  }
  return faces;
}

Result<std::optional<FaceWithAggregate>> LoadFace(Connection& c, const std::string& id) {
  std::optional<FaceWithAggregate> face;
  {
    auto s = c.Prepare(std::string(kSelectFaces) + "WHERE f.id = ?1");
    if (!s) return Unexpected(s.error());
    (*s)->Bind(1, id);
    auto row = (*s)->Step();
    if (!row) return Unexpected(row.error());
    if (!*row) return face;
    face = FaceFromRow(**s);
  }
  auto s = c.Prepare("SELECT intent, n FROM face_intents WHERE face_id = ?1 ORDER BY intent");
  if (!s) return Unexpected(s.error());
  (*s)->Bind(1, id);
  for (;;) {
    auto row = (*s)->Step();
    if (!row) return Unexpected(row.error());
    if (!*row) break;
    face->aggregate.intents[(*s)->ColumnText(0)] = (*s)->ColumnInt(1);
  }
  return face;
}

namespace {

// The ids of LoadSurveyNext's order; limit < 0: all of them. Every face has its aggregate
// row (UpsertFace, migration 0005), so the order is a walk of the index face_aggregates_by_n
// that stops after `limit` unrated faces: no sort, no read of the faces beyond them.
Result<std::vector<std::string>> LoadSurveyNextIds(Connection& c, const std::string& participant_id,
                                                   std::int64_t limit) {
  std::vector<std::string> ids;
  auto s = c.Prepare(
      "SELECT a.face_id FROM face_aggregates a WHERE NOT EXISTS (SELECT 1 FROM responses r "
      "WHERE r.participant_id = ?1 AND r.face_id = a.face_id) ORDER BY a.n, a.face_id LIMIT ?2");
  if (!s) return Unexpected(s.error());
  (*s)->Bind(1, participant_id);
  (*s)->Bind(2, limit);
  for (;;) {
    auto row = (*s)->Step();
    if (!row) return Unexpected(row.error());
    if (!*row) break;
    ids.push_back((*s)->ColumnText(0));
  }
  return ids;
}

// The integer that `sql` (one row, one column, ?1 = the participant) answers.
Result<std::int64_t> CountFor(Connection& c, std::string_view sql,
                              const std::string& participant_id) {
  auto s = c.Prepare(sql);
  if (!s) return Unexpected(s.error());
  (*s)->Bind(1, participant_id);
  auto row = (*s)->Step();
  if (!row) return Unexpected(row.error());
  return *row ? (*s)->ColumnInt(0) : 0;
}

}  // namespace

Result<std::vector<FaceWithAggregate>> LoadSurveyNext(Connection& c,
                                                      const std::string& participant_id,
                                                      int limit) {
  auto ids = LoadSurveyNextIds(c, participant_id, limit);
  if (!ids) return Unexpected(ids.error());
  std::vector<FaceWithAggregate> faces;
  for (const std::string& id : *ids) {
    auto face = LoadFace(c, id);
    if (!face) return Unexpected(face.error());
    if (*face) faces.push_back(std::move(**face));
  }
  return faces;
}

// Counting and membership are the database's: `remaining` is a COUNT, each face of `first`
// one indexed membership test, and the rest of the answer the head of the order, bounded by
// `limit` plus the faces it may have to skip (those excluded or already taken). It read
// every unrated id in order and built a std::set of them per call before.
Result<SurveyNextResult> LoadSurveyNextFor(Connection& c, const std::string& participant_id,
                                           int limit, const std::vector<std::string>& first,
                                           const std::set<std::string>& excluded) {
  SurveyNextResult out;
  // The faces, less the distinct faces the participant rated (a pair rated twice before the
  // one-rating rule counts once): the participant's responses only, by their index.
  auto remaining = CountFor(c,
                            "SELECT (SELECT count(*) FROM faces) - (SELECT count(DISTINCT "
                            "r.face_id) FROM responses r JOIN faces f ON f.id = r.face_id "
                            "WHERE r.participant_id = ?1)",
                            participant_id);
  if (!remaining) return Unexpected(remaining.error());
  out.remaining = *remaining;
  const auto wanted = static_cast<std::size_t>(std::max(limit, 0));
  std::vector<std::string> chosen;
  auto free = [&](const std::string& id) {
    return excluded.count(id) == 0 && std::find(chosen.begin(), chosen.end(), id) == chosen.end();
  };
  if (!first.empty()) {
    auto s = c.Prepare(
        "SELECT 1 FROM faces f WHERE f.id = ?1 AND NOT EXISTS (SELECT 1 FROM responses r "
        "WHERE r.participant_id = ?2 AND r.face_id = f.id)");
    if (!s) return Unexpected(s.error());
    for (const std::string& id : first) {
      if (chosen.size() >= wanted) break;
      if (!free(id)) continue;
      (*s)->Reset();
      (*s)->Bind(1, id);
      (*s)->Bind(2, participant_id);
      auto row = (*s)->Step();
      if (!row) return Unexpected(row.error());
      if (*row) chosen.push_back(id);
    }
  }
  if (chosen.size() < wanted) {
    // The order's rows skipped are the excluded ones and the k already taken from `first`:
    // wanted - k more are needed, so wanted + |excluded| rows of it are enough.
    auto ids =
        LoadSurveyNextIds(c, participant_id, static_cast<std::int64_t>(wanted + excluded.size()));
    if (!ids) return Unexpected(ids.error());
    for (const std::string& id : *ids) {
      if (chosen.size() >= wanted) break;
      if (free(id)) chosen.push_back(id);
    }
  }
  for (const std::string& id : chosen) {
    auto face = LoadFace(c, id);
    if (!face) return Unexpected(face.error());
    if (*face) out.faces.push_back(std::move(**face));
  }
  return out;
}

Result<SurveyCandidates> LoadSurveyCandidates(Connection& c, const std::string& participant_id) {
  SurveyCandidates out;
  auto faces = LoadFaces(c);
  if (!faces) return Unexpected(faces.error());
  out.faces = std::move(*faces);
  auto ids = LoadSurveyNextIds(c, participant_id, -1);
  if (!ids) return Unexpected(ids.error());
  for (const std::string& id : *ids) {
    auto it = std::lower_bound(
        out.faces.begin(), out.faces.end(), id,
        [](const FaceWithAggregate& f, const std::string& key) { return f.face.id < key; });
    if (it != out.faces.end() && it->face.id == id) {
      out.unrated.push_back(static_cast<std::size_t>(it - out.faces.begin()));
    }
  }
  auto rated =
      CountFor(c, "SELECT count(*) FROM responses WHERE participant_id = ?1", participant_id);
  if (!rated) return Unexpected(rated.error());
  out.rated = *rated;
  return out;
}

Result<AdaptiveFaceResult> CreateAdaptiveFace(Connection& c, const AdaptiveFaceRequest& request,
                                              const std::string& now) {
  auto faces = LoadFaces(c);
  if (!faces) return Unexpected(faces.error());
  AdaptiveFaceResult result;
  double nearest = std::numeric_limits<double>::infinity();
  for (const auto& f : *faces) {
    if (IsAdaptiveLabel(f.face.label)) ++result.adaptive_faces;
    if (f.face.label == request.face.label) ++result.same_label;
    const double d = f.face.id == request.face.id
                         ? 0.0
                         : request.distance(f.face.features, request.face.features);
    if (d < nearest) {
      nearest = d;
      result.id = f.face.id;
    }
  }
  if (nearest < request.min_distance || nearest == 0.0) return result;
  result.id.clear();
  if (result.adaptive_faces >= request.max_faces) return result;
  if (request.max_same_label > 0 && result.same_label >= request.max_same_label) return result;
  auto created = UpsertFaces(c, {request.face}, now);
  if (!created) return Unexpected(created.error());
  result.created = true;
  result.id = request.face.id;
  ++result.adaptive_faces;
  ++result.same_label;
  return result;
}

Result<std::vector<std::string>> LoadMissingFaces(Connection& c,
                                                  const std::vector<std::string>& ids) {
  std::vector<std::string> missing;
  std::set<std::string> seen;
  for (const std::string& id : ids) {
    if (!seen.insert(id).second) continue;
    auto exists = FaceExists(c, id);
    if (!exists) return Unexpected(exists.error());
    if (!*exists) missing.push_back(id);
  }
  return missing;
}

Result<Counts> LoadCounts(Connection& c) {
  Counts counts;
  auto faces = c.QueryInt("SELECT count(*) FROM faces");
  if (!faces) return Unexpected(faces.error());
  auto responses = TotalResponses(c);
  if (!responses) return Unexpected(responses.error());
  counts.faces = *faces;
  counts.responses = *responses;
  return counts;
}

Result<UpsertFacesResult> UpsertFaces(Connection& c, const std::vector<Face>& faces,
                                      const std::string& now) {
  UpsertFacesResult result;
  for (std::size_t i = 0; i < faces.size(); ++i) {
    const Face& f = faces[i];
    const std::string field = fmt::format("faces[{}]", i);
    if (f.id.empty()) {
      return Unexpected(Status::InvalidArgument("the face id is empty", field + ".id"));
    }
    if (std::string bad = NonFiniteFeature(f, field); !bad.empty()) {
      return Unexpected(
          Status::InvalidArgument(fmt::format("{}: features must be finite", field), bad));
    }
    auto exists = FaceExists(c, f.id);
    if (!exists) return Unexpected(exists.error());
    if (Status st = UpsertFace(c, f, now); !st.ok()) return Unexpected(st);
    ++(*exists ? result.updated : result.created);
  }
  return result;
}

}  // namespace smiled::server::storage::jobs
