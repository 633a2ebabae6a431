// Responses: the idempotent, all-or-nothing batch insert and its aggregate deltas
// (store_jobs.h, Store::InsertResponses).
#include <map>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "server/storage/rfc3339.h"
#include "server/storage/store_jobs.h"

namespace smiled::server::storage::jobs {

namespace {

constexpr std::int64_t kMaxAbsQuality = 1'000'000;

// The per-face effect of one batch, merged into face_aggregates at the end of the job.
struct FaceDelta {
  Aggregate moments;
  std::int64_t sum = 0;
  std::int64_t sum_sq = 0;
  std::map<std::string, std::int64_t> intents;
};

// The stored aggregate of `face_id` (zero if it has no row yet).
struct StoredAggregate {
  Aggregate moments;
  std::int64_t sum = 0;
  std::int64_t sum_sq = 0;
};

Result<StoredAggregate> ReadAggregate(Connection& c, const std::string& face_id) {
  StoredAggregate out;
  auto s = c.Prepare(
      "SELECT n, mean, m2, sum_quality, sum_quality_sq FROM face_aggregates WHERE face_id = ?1");
  if (!s) return Unexpected(s.error());
  (*s)->Bind(1, face_id);
  auto row = (*s)->Step();
  if (!row) return Unexpected(row.error());
  if (!*row) return out;
  auto a = Aggregate::FromMoments((*s)->ColumnInt(0), (*s)->ColumnDouble(1), (*s)->ColumnDouble(2));
  if (!a) {
    return Unexpected(Status::DataLoss(
        fmt::format("face_aggregates row of '{}' is corrupt: {}", face_id, a.error().message())));
  }
  out.moments = *a;
  out.sum = (*s)->ColumnInt(3);
  out.sum_sq = (*s)->ColumnInt(4);
  return out;
}

Status ApplyDelta(Connection& c, const std::string& face_id, const FaceDelta& d) {
  auto current = ReadAggregate(c, face_id);
  if (!current) return current.error();
  current->moments.Merge(d.moments);  // Chan, Golub & LeVeque (1979), see smiled/stats.h
  // The stored moments are those of the exact sums, in any arrival order (MomentsFromSums).
  const auto [mean, m2] = QualityAggregate::MomentsFromSums(
      current->moments.n(), current->sum + d.sum, current->sum_sq + d.sum_sq);
  auto s = c.Prepare(
      "INSERT INTO face_aggregates (face_id, n, mean, m2, sum_quality, sum_quality_sq) "
      "VALUES (?1, ?2, ?3, ?4, ?5, ?6) ON CONFLICT (face_id) DO UPDATE SET n = excluded.n, "
      "mean = excluded.mean, m2 = excluded.m2, sum_quality = excluded.sum_quality, "
      "sum_quality_sq = excluded.sum_quality_sq");
  if (!s) return s.error();
  (*s)->Bind(1, face_id)
      .Bind(2, current->moments.n())
      .Bind(3, mean)
      .Bind(4, m2)
      .Bind(5, current->sum + d.sum)
      .Bind(6, current->sum_sq + d.sum_sq);
  if (Status st = (*s)->Run(); !st.ok()) return st;
  for (const auto& [intent, n] : d.intents) {
    auto t = c.Prepare(
        "INSERT INTO face_intents (face_id, intent, n) VALUES (?1, ?2, ?3) "
        "ON CONFLICT (face_id, intent) DO UPDATE SET n = n + excluded.n");
    if (!t) return t.error();
    (*t)->Bind(1, face_id).Bind(2, intent).Bind(3, n);
    if (Status st = (*t)->Run(); !st.ok()) return st;
  }
  return Status::Ok();
}

// The caller errors the store can name for one item (before touching the database).
Status CheckItem(const Response& r, const std::string& field) {
  if (r.id.empty()) return Status::InvalidArgument("the response id is empty", field + ".id");
  // Scores are small integers on the configured scale (the caller validates it); this
  // bound only keeps the exact sums of face_aggregates from overflowing.
  if (r.quality < -kMaxAbsQuality || r.quality > kMaxAbsQuality) {
    return Status::InvalidArgument(
        fmt::format("{}: quality {} is outside the storable range", field, r.quality),
        field + ".quality");
  }
  if (r.shown_ms && *r.shown_ms < 0) {
    return Status::InvalidArgument(fmt::format("{}: shown_ms must be >= 0", field),
                                   field + ".shown_ms");
  }
  return Status::Ok();
}

// Describes how a stored response (face_id, participant_id, quality, intent, created_at,
// shown_ms) differs from a replayed one ("" if identical).
std::string Difference(const Statement& stored, const Response& r) {
  std::vector<std::string> diffs;
  if (stored.ColumnText(0) != r.face_id) diffs.emplace_back("face_id");
  if (stored.ColumnText(1) != r.participant_id) diffs.emplace_back("participant_id");
  if (stored.ColumnInt(2) != r.quality) diffs.emplace_back("quality");
  if (stored.ColumnText(3) != r.intent) diffs.emplace_back("intent");
  if (!SameInstant(stored.ColumnText(4), r.created_at)) diffs.emplace_back("created_at");
  const std::optional<std::int64_t> shown =
      stored.ColumnIsNull(5) ? std::nullopt : std::optional<std::int64_t>(stored.ColumnInt(5));
  if (shown != r.shown_ms) diffs.emplace_back("shown_ms");
  return fmt::format("{}", fmt::join(diffs, ", "));
}

// Inserts the row unless its id is stored; true if it was inserted.
Result<bool> InsertRow(Connection& c, const std::string& id, const Response& r,
                       const std::string& received_at, const std::string& field) {
  auto s = c.Prepare(
      "INSERT INTO responses (id, face_id, participant_id, quality, intent, created_at, "
      "received_at, shown_ms) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8) ON CONFLICT (id) DO "
      "NOTHING");
  if (!s) return Unexpected(s.error());
  (*s)->Bind(1, id)
      .Bind(2, r.face_id)
      .Bind(3, r.participant_id)
      .Bind(4, r.quality)
      .Bind(5, r.intent)
      .Bind(6, r.created_at)
      .Bind(7, received_at);
  if (r.shown_ms) {
    (*s)->Bind(8, *r.shown_ms);
  } else {
    (*s)->BindNull(8);
  }
  if (Status st = (*s)->Run(); !st.ok()) {
    if (IsSqliteConstraint((*s)->last_rc())) {
      return Unexpected(Status::InvalidArgument(
          fmt::format("{}: rejected by the database: {}", field, st.message()), field));
    }
    return Unexpected(st);
  }
  return c.changes() > 0;
}

// How the stored response `id` differs from `r` ("" for a replay).
Result<std::string> CompareStored(Connection& c, const std::string& id, const Response& r) {
  auto s = c.Prepare(
      "SELECT face_id, participant_id, quality, intent, created_at, shown_ms FROM responses "
      "WHERE id = ?1");
  if (!s) return Unexpected(s.error());
  (*s)->Bind(1, id);
  auto row = (*s)->Step();
  if (!row) return Unexpected(row.error());
  if (!*row) return Unexpected(Status::Internal("conflicting response vanished"));
  return Difference(**s, r);
}

// The first response (lowest seq) of r's (participant_id, face_id) other than `id`; empty
// when there is none. Run after inserting `id`, so earlier items of the batch count too.
Result<std::string> OtherRatingOfPair(Connection& c, const std::string& id, const Response& r) {
  auto s = c.Prepare(
      "SELECT id FROM responses WHERE participant_id = ?1 AND face_id = ?2 AND id <> ?3 "
      "ORDER BY seq LIMIT 1");
  if (!s) return Unexpected(s.error());
  (*s)->Bind(1, r.participant_id).Bind(2, r.face_id).Bind(3, id);
  auto row = (*s)->Step();
  if (!row) return Unexpected(row.error());
  return *row ? (*s)->ColumnText(0) : std::string();
}

class FaceCache {
 public:
  Result<bool> Exists(Connection& c, const std::string& face_id) {
    auto known = exists_.find(face_id);
    if (known != exists_.end()) return known->second;
    auto missing = LoadMissingFaces(c, {face_id});
    if (!missing) return Unexpected(missing.error());
    return exists_.emplace(face_id, missing->empty()).first->second;
  }

 private:
  std::map<std::string, bool> exists_;
};

Status ConflictError(const std::vector<ResponseConflict>& conflicts) {
  const ResponseConflict& first = conflicts.front();
  const std::string field = fmt::format("responses[{}]", first.index);
  std::string more;
  if (conflicts.size() > 1) more = fmt::format(" and {} more", conflicts.size() - 1);
  if (!first.rated_by.empty()) {
    return Status::AlreadyExists(
        fmt::format("{}: the participant has already rated this face (response '{}'){}", field,
                    first.rated_by, more),
        field + ".face_id");
  }
  return Status::AlreadyExists(
      fmt::format("{}: response id '{}' is already stored with different content ({} "
                  "differ){}",
                  field, first.id, first.differs, more),
      field + ".id");
}

}  // namespace

std::string CanonicalResponseId(std::string_view id) {
  std::string out(id);
  for (char& ch : out) {
    if (ch >= 'A' && ch <= 'Z') ch = static_cast<char>(ch - 'A' + 'a');
  }
  return out;
}

Result<InsertResponsesResult> InsertResponses(Connection& c, const std::vector<Response>& responses,
                                              const std::string& received_at,
                                              std::vector<ResponseConflict>* conflicts) {
  InsertResponsesResult result;
  conflicts->clear();
  FaceCache faces;
  std::map<std::string, FaceDelta> deltas;
  std::map<std::string, std::size_t> inserted_at;  // canonical id -> item that inserted it
  for (std::size_t i = 0; i < responses.size(); ++i) {
    const Response& r = responses[i];
    const std::string field = fmt::format("responses[{}]", i);
    if (Status st = CheckItem(r, field); !st.ok()) return Unexpected(st);
    auto known = faces.Exists(c, r.face_id);
    if (!known) return Unexpected(known.error());
    if (!*known) {
      return Unexpected(Status::InvalidArgument(
          fmt::format("{}: unknown face '{}'", field, r.face_id), field + ".face_id"));
    }
    const std::string id = CanonicalResponseId(r.id);
    auto inserted = InsertRow(c, id, r, received_at, field);
    if (!inserted) return Unexpected(inserted.error());
    if (!*inserted) {  // the id is stored already: a replay or a conflict
      auto diff = CompareStored(c, id, r);
      if (!diff) return Unexpected(diff.error());
      if (!diff->empty()) {
        const auto first = inserted_at.find(id);
        conflicts->push_back(
            {i, id, std::move(*diff),
             first == inserted_at.end() ? std::nullopt : std::optional<std::size_t>(first->second),
             ""});
      }
      ++result.duplicates;
      continue;
    }
    // Issue 15: one rating per (participant, face); a second under a new id is refused.
    auto other = OtherRatingOfPair(c, id, r);
    if (!other) return Unexpected(other.error());
    if (!other->empty()) {
      const auto first = inserted_at.find(*other);
      conflicts->push_back(
          {i, id, "",
           first == inserted_at.end() ? std::nullopt : std::optional<std::size_t>(first->second),
           std::move(*other)});
      continue;
    }
    ++result.accepted;
    inserted_at.emplace(id, i);
    FaceDelta& d = deltas[r.face_id];
    (void)d.moments.Add(static_cast<double>(r.quality));  // finite: an integer
    d.sum += r.quality;
    d.sum_sq += r.quality * r.quality;
    ++d.intents[r.intent];
  }
  if (!conflicts->empty()) return Unexpected(ConflictError(*conflicts));  // rolled back
  for (const auto& [face_id, d] : deltas) {
    if (Status st = ApplyDelta(c, face_id, d); !st.ok()) return Unexpected(st);
  }
  return result;
}

}  // namespace smiled::server::storage::jobs
