#include "server/storage/store.h"

#include <unistd.h>

#include <cctype>
#include <cerrno>

#include <sqlite3.h>

#include <bit>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <map>
#include <set>
#include <system_error>
#include <utility>

#include <fmt/format.h>

namespace smiled::server::storage {

namespace {

// ---- small helpers --------------------------------------------------------------------

Status ExecCached(Connection& c, std::string_view sql) {
  auto stmt = c.Prepare(sql);
  if (!stmt) return stmt.error();
  return (*stmt)->Run();
}

// Prefixes a storage fault's message with what was being done; other statuses unchanged.
Status Context(Status st, std::string_view what) {
  if (st.ok()) return st;
  return Status(st.code(), fmt::format("{}: {}", what, st.message()), st.field());
}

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

// The trainer's input, canonically: ids, features, n and exact score sums (Welford's
// floating-point moments depend on insertion order; the integer sums do not).
std::string Fingerprint(const std::vector<FaceWithAggregate>& faces, std::int64_t responses) {
  Fnv1a h;
  h.Int(static_cast<std::int64_t>(faces.size()));
  for (const auto& f : faces) {
    h.Bytes(f.face.id);
    h.Double(f.face.features.lip_corner_angle);
    h.Double(f.face.features.lip_corner_extension);
    h.Double(f.face.features.dental_show);
    h.Int(f.aggregate.n);
    h.Int(f.aggregate.sum_quality);
    h.Int(f.aggregate.sum_quality_sq);
  }
  return fmt::format("v1-r{}-{:016x}", responses, h.value());
}

constexpr std::string_view kSelectFaces =
    "SELECT f.id, f.label, f.lip_corner_angle, f.lip_corner_extension, f.dental_show, "
    "f.created_at, f.updated_at, COALESCE(a.n, 0), COALESCE(a.mean, 0), COALESCE(a.m2, 0), "
    "COALESCE(a.sum_quality, 0), COALESCE(a.sum_quality_sq, 0) "
    "FROM faces f LEFT JOIN face_aggregates a ON a.face_id = f.id ";

FaceWithAggregate FaceFromRow(const Statement& s) {
  FaceWithAggregate f;
  f.face.id = s.ColumnText(0);
  f.face.label = s.ColumnText(1);
  f.face.features.lip_corner_angle = s.ColumnDouble(2);
  f.face.features.lip_corner_extension = s.ColumnDouble(3);
  f.face.features.dental_show = s.ColumnDouble(4);
  f.face.created_at = s.ColumnText(5);
  f.face.updated_at = s.ColumnText(6);
  f.aggregate.n = s.ColumnInt(7);
  f.aggregate.mean = s.ColumnDouble(8);
  f.aggregate.m2 = s.ColumnDouble(9);
  f.aggregate.sum_quality = s.ColumnInt(10);
  f.aggregate.sum_quality_sq = s.ColumnInt(11);
  return f;
}

// All faces (ordered by id) with aggregates and intent counts.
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

// One face with aggregate and intents; nullopt if absent.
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

Result<std::int64_t> TotalResponses(Connection& c) {
  // Every response belongs to exactly one face and bumps its aggregate in the same
  // transaction, so the sum of n is the response count, in O(faces).
  return c.QueryInt("SELECT COALESCE(SUM(n), 0) FROM face_aggregates");
}

bool AllFinite(const FaceFeatures& f) {
  return std::isfinite(f.lip_corner_angle) && std::isfinite(f.lip_corner_extension) &&
         std::isfinite(f.dental_show);
}

// The per-face effect of one batch, merged into face_aggregates at the end of the job.
struct FaceDelta {
  Aggregate moments;
  std::int64_t sum = 0;
  std::int64_t sum_sq = 0;
  std::map<std::string, std::int64_t> intents;
};

Status ApplyDelta(Connection& c, const std::string& face_id, const FaceDelta& d) {
  Aggregate current;
  std::int64_t sum = 0, sum_sq = 0;
  {
    auto s = c.Prepare(
        "SELECT n, mean, m2, sum_quality, sum_quality_sq FROM face_aggregates WHERE face_id = "
        "?1");
    if (!s) return s.error();
    (*s)->Bind(1, face_id);
    auto row = (*s)->Step();
    if (!row) return row.error();
    if (*row) {
      auto a =
          Aggregate::FromMoments((*s)->ColumnInt(0), (*s)->ColumnDouble(1), (*s)->ColumnDouble(2));
      if (!a) {
        return Status::DataLoss(fmt::format("face_aggregates row of '{}' is corrupt: {}", face_id,
                                            a.error().message()));
      }
      current = *a;
      sum = (*s)->ColumnInt(3);
      sum_sq = (*s)->ColumnInt(4);
    }
  }
  current.Merge(d.moments);  // Chan, Golub & LeVeque (1979), see smiled/stats.h
  auto s = c.Prepare(
      "INSERT INTO face_aggregates (face_id, n, mean, m2, sum_quality, sum_quality_sq) "
      "VALUES (?1, ?2, ?3, ?4, ?5, ?6) ON CONFLICT (face_id) DO UPDATE SET n = excluded.n, "
      "mean = excluded.mean, m2 = excluded.m2, sum_quality = excluded.sum_quality, "
      "sum_quality_sq = excluded.sum_quality_sq");
  if (!s) return s.error();
  (*s)->Bind(1, face_id)
      .Bind(2, current.n())
      .Bind(3, current.mean())
      .Bind(4, current.m2())
      .Bind(5, sum + d.sum)
      .Bind(6, sum_sq + d.sum_sq);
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

// Describes how a stored response differs from a replayed one ("" if identical).
std::string Difference(const Statement& stored, const Response& r) {
  std::vector<std::string> diffs;
  if (stored.ColumnText(0) != r.face_id) diffs.emplace_back("face_id");
  if (stored.ColumnText(1) != r.participant_id) diffs.emplace_back("participant_id");
  if (stored.ColumnInt(2) != r.quality) diffs.emplace_back("quality");
  if (stored.ColumnText(3) != r.intent) diffs.emplace_back("intent");
  if (stored.ColumnText(4) != r.created_at) diffs.emplace_back("created_at");
  std::string out;
  for (const auto& d : diffs) out += (out.empty() ? "" : ", ") + d;
  return out;
}

constexpr std::int64_t kMaxAbsQuality = 1'000'000;

Result<InsertResponsesResult> InsertResponsesJob(Connection& c,
                                                 const std::vector<Response>& responses,
                                                 const std::string& received_at) {
  InsertResponsesResult result;
  std::map<std::string, bool> face_exists;
  std::map<std::string, FaceDelta> deltas;
  for (std::size_t i = 0; i < responses.size(); ++i) {
    const Response& r = responses[i];
    const std::string field = fmt::format("responses[{}]", i);
    if (r.id.empty()) {
      return Unexpected(Status::InvalidArgument("the response id is empty", field + ".id"));
    }
    // Scores are small integers on the configured scale (the caller validates it); this
    // bound only keeps the exact sums of face_aggregates from overflowing.
    if (r.quality < -kMaxAbsQuality || r.quality > kMaxAbsQuality) {
      return Unexpected(Status::InvalidArgument(
          fmt::format("{}: quality {} is outside the storable range", field, r.quality),
          field + ".quality"));
    }
    auto known = face_exists.find(r.face_id);
    if (known == face_exists.end()) {
      auto s = c.Prepare("SELECT 1 FROM faces WHERE id = ?1");
      if (!s) return Unexpected(s.error());
      (*s)->Bind(1, r.face_id);
      auto row = (*s)->Step();
      if (!row) return Unexpected(row.error());
      known = face_exists.emplace(r.face_id, *row).first;
    }
    if (!known->second) {
      return Unexpected(Status::InvalidArgument(
          fmt::format("{}: unknown face '{}'", field, r.face_id), field + ".face_id"));
    }
    {
      auto s = c.Prepare(
          "INSERT INTO responses (id, face_id, participant_id, quality, intent, created_at, "
          "received_at) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7) ON CONFLICT (id) DO NOTHING");
      if (!s) return Unexpected(s.error());
      (*s)->Bind(1, r.id)
          .Bind(2, r.face_id)
          .Bind(3, r.participant_id)
          .Bind(4, r.quality)
          .Bind(5, r.intent)
          .Bind(6, r.created_at)
          .Bind(7, received_at);
      if (Status st = (*s)->Run(); !st.ok()) {
        if (((*s)->last_rc() & 0xff) == SQLITE_CONSTRAINT) {
          return Unexpected(Status::InvalidArgument(
              fmt::format("{}: rejected by the database: {}", field, st.message()), field));
        }
        return Unexpected(st);
      }
    }
    if (c.changes() == 0) {  // the id is stored already: a replay or a conflict
      auto s = c.Prepare(
          "SELECT face_id, participant_id, quality, intent, created_at FROM responses "
          "WHERE id = ?1");
      if (!s) return Unexpected(s.error());
      (*s)->Bind(1, r.id);
      auto row = (*s)->Step();
      if (!row) return Unexpected(row.error());
      if (!*row) return Unexpected(Status::Internal("conflicting response vanished"));
      const std::string diff = Difference(**s, r);
      if (!diff.empty()) {
        return Unexpected(Status::AlreadyExists(
            fmt::format("{}: response id '{}' is already stored with different content "
                        "({} differ)",
                        field, r.id, diff),
            field + ".id"));
      }
      ++result.duplicates;
      continue;
    }
    ++result.accepted;
    FaceDelta& d = deltas[r.face_id];
    (void)d.moments.Add(static_cast<double>(r.quality));  // finite: an integer
    d.sum += r.quality;
    d.sum_sq += r.quality * r.quality;
    ++d.intents[r.intent];
  }
  for (const auto& [face_id, d] : deltas) {
    if (Status st = ApplyDelta(c, face_id, d); !st.ok()) return Unexpected(st);
  }
  return result;
}

Result<UpsertFacesResult> UpsertFacesJob(Connection& c, const std::vector<Face>& faces,
                                         const std::string& now) {
  UpsertFacesResult result;
  for (std::size_t i = 0; i < faces.size(); ++i) {
    const Face& f = faces[i];
    const std::string field = fmt::format("faces[{}]", i);
    if (f.id.empty()) {
      return Unexpected(Status::InvalidArgument("the face id is empty", field + ".id"));
    }
    if (!AllFinite(f.features)) {
      const char* which = !std::isfinite(f.features.lip_corner_angle)       ? "lip_corner_angle"
                          : !std::isfinite(f.features.lip_corner_extension) ? "lip_corner_extension"
                                                                            : "dental_show";
      return Unexpected(Status::InvalidArgument(fmt::format("{}: features must be finite", field),
                                                fmt::format("{}.features.{}", field, which)));
    }
    bool exists = false;
    {
      auto s = c.Prepare("SELECT 1 FROM faces WHERE id = ?1");
      if (!s) return Unexpected(s.error());
      (*s)->Bind(1, f.id);
      auto row = (*s)->Step();
      if (!row) return Unexpected(row.error());
      exists = *row;
    }
    {
      auto s = c.Prepare(
          "INSERT INTO faces (id, label, lip_corner_angle, lip_corner_extension, dental_show, "
          "created_at, updated_at) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?6) ON CONFLICT (id) DO "
          "UPDATE SET label = excluded.label, lip_corner_angle = excluded.lip_corner_angle, "
          "lip_corner_extension = excluded.lip_corner_extension, dental_show = "
          "excluded.dental_show, updated_at = excluded.updated_at");
      if (!s) return Unexpected(s.error());
      (*s)->Bind(1, f.id)
          .Bind(2, f.label)
          .Bind(3, f.features.lip_corner_angle)
          .Bind(4, f.features.lip_corner_extension)
          .Bind(5, f.features.dental_show)
          .Bind(6, now);
      if (Status st = (*s)->Run(); !st.ok()) return Unexpected(st);
    }
    {
      auto s = c.Prepare("INSERT OR IGNORE INTO face_aggregates (face_id) VALUES (?1)");
      if (!s) return Unexpected(s.error());
      (*s)->Bind(1, f.id);
      if (Status st = (*s)->Run(); !st.ok()) return Unexpected(st);
    }
    if (exists) {
      ++result.updated;
    } else {
      ++result.created;
    }
  }
  return result;
}

ModelRecord ModelFromRow(const Statement& s) {
  ModelRecord m;
  m.version = s.ColumnInt(0);
  m.created_at = s.ColumnText(1);
  m.fingerprint = s.ColumnText(2);
  m.json = s.ColumnText(3);
  return m;
}

// Opens and configures one connection of the store.
Result<std::unique_ptr<Connection>> OpenConfigured(const StoreOptions& o, int flags, bool writer) {
  auto c = Connection::Open(o.path, flags);
  if (!c) {
    return Unexpected(Status(
        c.error().code() == StatusCode::kDataLoss ? StatusCode::kDataLoss
                                                  : StatusCode::kUnavailable,
        fmt::format("{} (check that the directory exists and is writable)", c.error().message())));
  }
  std::string pragmas = fmt::format("PRAGMA busy_timeout = {};", o.busy_timeout_ms);
  if (!writer) pragmas += "PRAGMA query_only = 1;";
  if (Status st = (*c)->Exec(pragmas); !st.ok()) return Unexpected(st);
  return c;
}

}  // namespace

// ---- options --------------------------------------------------------------------------

std::string_view SynchronousName(Synchronous s) {
  switch (s) {
    case Synchronous::kFull:
      return "FULL";
    case Synchronous::kNormal:
      return "NORMAL";
    case Synchronous::kExtra:
      return "EXTRA";
  }
  return "FULL";
}

Result<Synchronous> ParseSynchronous(std::string_view text) {
  std::string upper(text);
  for (char& c : upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  for (Synchronous s : {Synchronous::kFull, Synchronous::kNormal, Synchronous::kExtra}) {
    if (upper == SynchronousName(s)) return s;
  }
  return Unexpected(Status::InvalidArgument(
      fmt::format("synchronous must be FULL, NORMAL or EXTRA, not '{}'", text), "synchronous"));
}

Status StoreOptions::Validate() const {
  if (path.empty()) return Status::InvalidArgument("the database path is empty", "path");
  if (busy_timeout_ms <= 0) {
    return Status::InvalidArgument("busy_timeout_ms must be > 0", "busy_timeout_ms");
  }
  if (max_readers <= 0) return Status::InvalidArgument("max_readers must be > 0", "max_readers");
  if (max_queued_jobs == 0) {
    return Status::InvalidArgument("max_queued_jobs must be > 0", "max_queued_jobs");
  }
  if (max_jobs_per_transaction == 0) {
    return Status::InvalidArgument("max_jobs_per_transaction must be > 0",
                                   "max_jobs_per_transaction");
  }
  if (max_page_count < 0) {
    return Status::InvalidArgument("max_page_count must be >= 0", "max_page_count");
  }
  return Status::Ok();
}

std::string FormatRfc3339(std::chrono::system_clock::time_point t) {
  using namespace std::chrono;
  const auto ms = duration_cast<milliseconds>(t.time_since_epoch()).count();
  auto secs = static_cast<std::time_t>(ms / 1000);
  auto millis = ms % 1000;
  if (millis < 0) {
    millis += 1000;
    --secs;
  }
  std::tm tm{};
  gmtime_r(&secs, &tm);
  return fmt::format("{:04}-{:02}-{:02}T{:02}:{:02}:{:02}.{:03}Z", tm.tm_year + 1900, tm.tm_mon + 1,
                     tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, millis);
}

// ---- reader pool ----------------------------------------------------------------------

// Up to max_readers read-only connections, opened on demand and reused.
// Thread-safety: Acquire/Close are thread-safe; a Lease is used by one thread.
class Store::ReaderPool {
 public:
  explicit ReaderPool(const StoreOptions& options) : options_(options) {}

  class Lease {
   public:
    Lease(ReaderPool* pool, std::unique_ptr<Connection> c) : pool_(pool), c_(std::move(c)) {}
    Lease(Lease&&) = default;
    Lease& operator=(Lease&&) = delete;
    ~Lease() {
      if (c_) pool_->Return(std::move(c_));
    }
    Connection& operator*() const { return *c_; }

   private:
    ReaderPool* pool_;
    std::unique_ptr<Connection> c_;
  };

  Result<Lease> Acquire() {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [this] { return closed_ || !idle_.empty() || open_ < options_.max_readers; });
    if (closed_) return Unexpected(Status::Unavailable("the store is closed"));
    if (!idle_.empty()) {
      auto c = std::move(idle_.back());
      idle_.pop_back();
      return Lease(this, std::move(c));
    }
    ++open_;
    lock.unlock();
    auto c = OpenConfigured(options_, SQLITE_OPEN_READWRITE, /*writer=*/false);
    if (!c) {
      lock.lock();
      --open_;
      cv_.notify_one();
      return Unexpected(c.error());
    }
    return Lease(this, std::move(*c));
  }

  // Waits for every leased connection to come back, then closes them all.
  void Close() {
    std::unique_lock<std::mutex> lock(mu_);
    closed_ = true;
    cv_.notify_all();
    cv_.wait(lock, [this] { return static_cast<int>(idle_.size()) == open_; });
    idle_.clear();
    open_ = 0;
  }

 private:
  void Return(std::unique_ptr<Connection> c) {
    std::lock_guard<std::mutex> lock(mu_);
    idle_.push_back(std::move(c));
    cv_.notify_all();
  }

  const StoreOptions& options_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<std::unique_ptr<Connection>> idle_;  // GUARDED_BY(mu_)
  int open_ = 0;                                   // GUARDED_BY(mu_): idle + leased
  bool closed_ = false;                            // GUARDED_BY(mu_)
};

// ---- open / close ---------------------------------------------------------------------

Result<std::unique_ptr<Store>> Store::Open(StoreOptions options) {
  if (Status st = options.Validate(); !st.ok()) return Unexpected(st);
  const std::string& path = options.path;
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path parent = fs::absolute(fs::path(path), ec).parent_path();
  if (!parent.empty() && !fs::is_directory(parent, ec)) {
    return Unexpected(Status::Unavailable(fmt::format(
        "cannot open database '{}': the directory '{}' does not exist", path, parent.string())));
  }
  if (fs::is_directory(fs::path(path), ec)) {
    return Unexpected(
        Status::Unavailable(fmt::format("cannot open database '{}': it is a directory", path)));
  }
  if (Status st = CheckFileHeader(path); !st.ok()) return Unexpected(st);
  // WAL needs the -wal and -shm files beside the database: say so plainly when the
  // directory cannot be written (a read-only mount stops root too; access() reports it).
  {
    const fs::path dir = parent.empty() ? fs::path(".") : parent;
    if (::access(dir.c_str(), W_OK) != 0 && (errno == EROFS || errno == EACCES)) {
      return Unexpected(Status::Unavailable(fmt::format(
          "cannot open database '{}': the directory '{}' is {}; smiled writes the database "
          "and its -wal/-shm files there",
          path, dir.string(), errno == EROFS ? "on a read-only filesystem" : "not writable")));
    }
  }

  OpenReport report;
  const bool exists_nonempty = fs::exists(path, ec) && fs::file_size(path, ec) > 0 && !ec;
  if (exists_nonempty) {
    // Identity first, on a read-only connection: a refused file is never written to.
    auto probe = OpenConfigured(options, SQLITE_OPEN_READONLY, /*writer=*/false);
    if (!probe) return Unexpected(probe.error());
    auto state = CheckDatabaseIdentity(**probe, options.quick_check);
    if (!state) return Unexpected(state.error());
    report.created = state->fresh;
  } else {
    report.created = true;
  }

  auto writer_conn =
      OpenConfigured(options, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, /*writer=*/true);
  if (!writer_conn) return Unexpected(writer_conn.error());
  Connection& w = **writer_conn;
  if (w.read_only()) {
    return Unexpected(Status::Unavailable(fmt::format(
        "database '{}' is read-only (file permissions or a read-only mount); smiled needs to "
        "write it",
        path)));
  }
  // Re-check on the writer (the file may have changed between the two opens).
  auto state = CheckDatabaseIdentity(w, /*quick_check=*/false);
  if (!state) return Unexpected(state.error());

  auto mode = w.QueryText("PRAGMA journal_mode = WAL");
  if (!mode) {
    return Unexpected(Context(mode.error(), fmt::format("cannot enable WAL on '{}'", path)));
  }
  if (!*mode || **mode != "wal") {
    return Unexpected(Status::Unavailable(fmt::format(
        "cannot enable WAL on '{}' (journal_mode stays '{}'); is the directory writable?", path,
        mode->value_or(""))));
  }
  if (Status st = w.Exec(fmt::format("PRAGMA synchronous = {}; PRAGMA foreign_keys = ON;",
                                     SynchronousName(options.synchronous)));
      !st.ok()) {
    return Unexpected(st);
  }

  const std::int64_t latest = LatestSchemaVersion();
  if (state->user_version < latest) {
    if (!options.migrate) {
      return Unexpected(Status::FailedPrecondition(fmt::format(
          "database '{}' has schema version {} but this smiled needs {}: run `smiled migrate`",
          path, state->user_version, latest)));
    }
    auto migrated = ApplyMigrations(w);
    if (!migrated) return Unexpected(migrated.error());
    report.migrations = *migrated;
  } else {
    report.migrations.from_version = report.migrations.to_version = state->user_version;
  }

  if (options.max_page_count > 0) {
    if (Status st = w.Exec(fmt::format("PRAGMA max_page_count = {}", options.max_page_count));
        !st.ok()) {
      return Unexpected(st);
    }
  }

  auto store =
      std::unique_ptr<Store>(new Store(std::move(options), std::move(report), nullptr, nullptr));
  if (store->open_report_.created) {
    // Best effort (a full quota must not stop the open): when and by what it was made.
    const std::string now = store->Now();
    (void)w.Exec(
        fmt::format("INSERT OR IGNORE INTO meta (key, value) VALUES ('created_at', '{}'), "
                    "('created_by', 'smiled {}')",
                    now, SMILED_VERSION));
  }
  store->writer_ = std::make_unique<GroupCommitWriter>(
      std::move(*writer_conn), GroupCommitOptions{store->options_.max_queued_jobs,
                                                  store->options_.max_jobs_per_transaction});
  store->readers_ = std::make_unique<ReaderPool>(store->options_);
  // A reader now, so a problem with read connections shows at open, not at first request.
  {
    auto lease = store->readers_->Acquire();
    if (!lease) return Unexpected(lease.error());
  }
  return store;
}

Store::Store(StoreOptions options, OpenReport report, std::unique_ptr<GroupCommitWriter> writer,
             std::unique_ptr<ReaderPool> readers)
    : options_(std::move(options)),
      open_report_(std::move(report)),
      writer_(std::move(writer)),
      readers_(std::move(readers)) {}

Store::~Store() { Close(); }

void Store::Close() {
  std::lock_guard<std::mutex> lock(close_mu_);
  if (closed_) return;
  closed_ = true;
  if (readers_) readers_->Close();  // so the final checkpoint can complete
  if (writer_) (void)writer_->Stop();
}

Result<OpenReport> MigrateDatabase(StoreOptions options) {
  options.migrate = true;
  auto store = Store::Open(std::move(options));
  if (!store) return Unexpected(store.error());
  OpenReport report = (*store)->open_report();
  (*store)->Close();
  return report;
}

std::string Store::Now() const {
  return FormatRfc3339(options_.clock ? options_.clock() : std::chrono::system_clock::now());
}

template <typename T>
Result<T> Store::Read(const std::function<Result<T>(Connection&)>& fn) {
  auto lease = readers_->Acquire();
  if (!lease) return Unexpected(lease.error());
  Connection& c = **lease;
  if (Status st = ExecCached(c, "BEGIN"); !st.ok()) return Unexpected(st);
  Result<T> result = fn(c);
  if (Status st = ExecCached(c, result ? "COMMIT" : "ROLLBACK"); !st.ok() && result) {
    return Unexpected(st);
  }
  return result;
}

// ---- faces ----------------------------------------------------------------------------

Result<UpsertFacesResult> Store::UpsertFaces(std::vector<Face> faces) {
  auto batch = std::make_shared<const std::vector<Face>>(std::move(faces));
  return writer_->Run<UpsertFacesResult>(
      [batch, now = Now()](Connection& c) { return UpsertFacesJob(c, *batch, now); });
}

Result<FaceWithAggregate> Store::GetFace(const std::string& id) {
  auto face =
      Read<std::optional<FaceWithAggregate>>([&](Connection& c) { return LoadFace(c, id); });
  if (!face) return Unexpected(face.error());
  if (!*face) return Unexpected(Status::NotFound(fmt::format("no face '{}'", id), "id"));
  return std::move(**face);
}

Result<std::vector<FaceWithAggregate>> Store::ListFaces() {
  return Read<std::vector<FaceWithAggregate>>([](Connection& c) { return LoadFaces(c); });
}

Result<std::vector<std::string>> Store::MissingFaces(std::vector<std::string> ids) {
  return Read<std::vector<std::string>>([&](Connection& c) -> Result<std::vector<std::string>> {
    auto s = c.Prepare("SELECT 1 FROM faces WHERE id = ?1");
    if (!s) return Unexpected(s.error());
    std::vector<std::string> missing;
    std::set<std::string> seen;
    for (const std::string& id : ids) {
      if (!seen.insert(id).second) continue;
      (*s)->Reset();
      (*s)->Bind(1, id);
      auto row = (*s)->Step();
      if (!row) return Unexpected(row.error());
      if (!*row) missing.push_back(id);
    }
    return missing;
  });
}

// ---- responses ------------------------------------------------------------------------

Result<InsertResponsesResult> Store::InsertResponses(std::vector<Response> responses) {
  auto batch = std::make_shared<const std::vector<Response>>(std::move(responses));
  return writer_->Run<InsertResponsesResult>(
      [batch, now = Now()](Connection& c) { return InsertResponsesJob(c, *batch, now); });
}

Result<std::optional<FaceWithAggregate>> Store::SurveyNext(const std::string& participant_id) {
  return Read<std::optional<FaceWithAggregate>>(
      [&](Connection& c) -> Result<std::optional<FaceWithAggregate>> {
        std::string id;
        {
          auto s = c.Prepare(
              "SELECT f.id FROM faces f LEFT JOIN face_aggregates a ON a.face_id = f.id "
              "WHERE NOT EXISTS (SELECT 1 FROM responses r WHERE r.participant_id = ?1 "
              "AND r.face_id = f.id) ORDER BY COALESCE(a.n, 0), f.id LIMIT 1");
          if (!s) return Unexpected(s.error());
          (*s)->Bind(1, participant_id);
          auto row = (*s)->Step();
          if (!row) return Unexpected(row.error());
          if (!*row) return std::optional<FaceWithAggregate>{};
          id = (*s)->ColumnText(0);
        }
        return LoadFace(c, id);
      });
}

Result<Counts> Store::GetCounts() {
  return Read<Counts>([](Connection& c) -> Result<Counts> {
    Counts counts;
    auto faces = c.QueryInt("SELECT count(*) FROM faces");
    if (!faces) return Unexpected(faces.error());
    auto responses = TotalResponses(c);
    if (!responses) return Unexpected(responses.error());
    counts.faces = *faces;
    counts.responses = *responses;
    return counts;
  });
}

// ---- trainer --------------------------------------------------------------------------

Result<TrainingSnapshot> Store::ReadTrainingSnapshot() {
  return Read<TrainingSnapshot>([](Connection& c) -> Result<TrainingSnapshot> {
    TrainingSnapshot snap;
    auto faces = LoadFaces(c);
    if (!faces) return Unexpected(faces.error());
    snap.faces = std::move(*faces);
    for (const auto& f : snap.faces) snap.responses += f.aggregate.n;
    snap.fingerprint = Fingerprint(snap.faces, snap.responses);
    return snap;
  });
}

Result<std::string> Store::DataFingerprint() {
  auto snap = ReadTrainingSnapshot();
  if (!snap) return Unexpected(snap.error());
  return std::move(snap->fingerprint);
}

// ---- models ---------------------------------------------------------------------------

Result<std::int64_t> Store::SaveModel(ModelRecord model) {
  if (model.version < 0) {
    return Unexpected(Status::InvalidArgument("model version must be >= 0", "version"));
  }
  if (model.created_at.empty()) model.created_at = Now();
  auto m = std::make_shared<const ModelRecord>(std::move(model));
  return writer_->Run<std::int64_t>([m](Connection& c) -> Result<std::int64_t> {
    std::int64_t version = m->version;
    if (version == 0) {
      auto next = c.QueryInt("SELECT COALESCE(MAX(version), 0) + 1 FROM models");
      if (!next) return Unexpected(next.error());
      version = *next;
    } else {
      auto s = c.Prepare("SELECT 1 FROM models WHERE version = ?1");
      if (!s) return Unexpected(s.error());
      (*s)->Bind(1, version);
      auto row = (*s)->Step();
      if (!row) return Unexpected(row.error());
      if (*row) {
        return Unexpected(Status::AlreadyExists(
            fmt::format("model version {} is already stored", version), "version"));
      }
    }
    auto s = c.Prepare(
        "INSERT INTO models (version, created_at, fingerprint, json) VALUES (?1, ?2, ?3, ?4)");
    if (!s) return Unexpected(s.error());
    (*s)->Bind(1, version).Bind(2, m->created_at).Bind(3, m->fingerprint).Bind(4, m->json);
    if (Status st = (*s)->Run(); !st.ok()) return Unexpected(st);
    return version;
  });
}

Result<std::optional<ModelRecord>> Store::LatestModel() {
  return Read<std::optional<ModelRecord>>([](Connection& c) -> Result<std::optional<ModelRecord>> {
    auto s = c.Prepare(
        "SELECT version, created_at, fingerprint, json FROM models ORDER BY version DESC LIMIT 1");
    if (!s) return Unexpected(s.error());
    auto row = (*s)->Step();
    if (!row) return Unexpected(row.error());
    if (!*row) return std::optional<ModelRecord>{};
    return std::optional<ModelRecord>(ModelFromRow(**s));
  });
}

Result<ModelRecord> Store::GetModel(std::int64_t version) {
  auto model = Read<std::optional<ModelRecord>>(
      [version](Connection& c) -> Result<std::optional<ModelRecord>> {
        auto s = c.Prepare(
            "SELECT version, created_at, fingerprint, json FROM models WHERE version = ?1");
        if (!s) return Unexpected(s.error());
        (*s)->Bind(1, version);
        auto row = (*s)->Step();
        if (!row) return Unexpected(row.error());
        if (!*row) return std::optional<ModelRecord>{};
        return std::optional<ModelRecord>(ModelFromRow(**s));
      });
  if (!model) return Unexpected(model.error());
  if (!*model) {
    return Unexpected(Status::NotFound(fmt::format("no model version {}", version), "version"));
  }
  return std::move(**model);
}

Result<std::vector<ModelInfo>> Store::ListModels() {
  return Read<std::vector<ModelInfo>>([](Connection& c) -> Result<std::vector<ModelInfo>> {
    auto s = c.Prepare(
        "SELECT version, created_at, fingerprint, length(CAST(json AS BLOB)) FROM models ORDER "
        "BY version");
    if (!s) return Unexpected(s.error());
    std::vector<ModelInfo> out;
    for (;;) {
      auto row = (*s)->Step();
      if (!row) return Unexpected(row.error());
      if (!*row) break;
      out.push_back(ModelInfo{(*s)->ColumnInt(0), (*s)->ColumnText(1), (*s)->ColumnText(2),
                              (*s)->ColumnInt(3)});
    }
    return out;
  });
}

// ---- rigs -----------------------------------------------------------------------------

Result<bool> Store::PutRig(Rig rig) {
  if (rig.id.empty()) return Unexpected(Status::InvalidArgument("the rig id is empty", "id"));
  if (rig.created_at.empty()) rig.created_at = Now();
  auto r = std::make_shared<const Rig>(std::move(rig));
  return writer_->Run<bool>([r](Connection& c) -> Result<bool> {
    bool exists = false;
    {
      auto s = c.Prepare("SELECT 1 FROM rigs WHERE id = ?1");
      if (!s) return Unexpected(s.error());
      (*s)->Bind(1, r->id);
      auto row = (*s)->Step();
      if (!row) return Unexpected(row.error());
      exists = *row;
    }
    auto s = c.Prepare(
        "INSERT INTO rigs (id, name, format, data, created_at) VALUES (?1, ?2, ?3, ?4, ?5) "
        "ON CONFLICT (id) DO UPDATE SET name = excluded.name, format = excluded.format, "
        "data = excluded.data, created_at = excluded.created_at");
    if (!s) return Unexpected(s.error());
    (*s)->Bind(1, r->id)
        .Bind(2, r->name)
        .Bind(3, r->format)
        .BindBlob(4, r->data)
        .Bind(5, r->created_at);
    if (Status st = (*s)->Run(); !st.ok()) return Unexpected(st);
    return !exists;
  });
}

Result<Store::FoundOrPutRig> Store::FindOrPutRig(Rig rig) {
  if (rig.id.empty()) return Unexpected(Status::InvalidArgument("the rig id is empty", "id"));
  if (rig.created_at.empty()) rig.created_at = Now();
  auto r = std::make_shared<const Rig>(std::move(rig));
  return writer_->Run<FoundOrPutRig>([r](Connection& c) -> Result<FoundOrPutRig> {
    FoundOrPutRig out;
    {
      auto s = c.Prepare(
          "INSERT INTO rigs (id, name, format, data, created_at) VALUES (?1, ?2, ?3, ?4, ?5) "
          "ON CONFLICT (id) DO NOTHING");
      if (!s) return Unexpected(s.error());
      (*s)->Bind(1, r->id)
          .Bind(2, r->name)
          .Bind(3, r->format)
          .BindBlob(4, r->data)
          .Bind(5, r->created_at);
      if (Status st = (*s)->Run(); !st.ok()) return Unexpected(st);
      out.created = c.changes() > 0;
    }
    auto s = c.Prepare("SELECT id, name, format, data, created_at FROM rigs WHERE id = ?1");
    if (!s) return Unexpected(s.error());
    (*s)->Bind(1, r->id);
    auto row = (*s)->Step();
    if (!row) return Unexpected(row.error());
    if (!*row) return Unexpected(Status::Internal(fmt::format("rig '{}' vanished", r->id)));
    out.rig = Rig{(*s)->ColumnText(0), (*s)->ColumnText(1), (*s)->ColumnText(2),
                  (*s)->ColumnBlob(3), (*s)->ColumnText(4)};
    return out;
  });
}

Result<Rig> Store::GetRig(const std::string& id) {
  auto rig = Read<std::optional<Rig>>([&](Connection& c) -> Result<std::optional<Rig>> {
    auto s = c.Prepare("SELECT id, name, format, data, created_at FROM rigs WHERE id = ?1");
    if (!s) return Unexpected(s.error());
    (*s)->Bind(1, id);
    auto row = (*s)->Step();
    if (!row) return Unexpected(row.error());
    if (!*row) return std::optional<Rig>{};
    return std::optional<Rig>(Rig{(*s)->ColumnText(0), (*s)->ColumnText(1), (*s)->ColumnText(2),
                                  (*s)->ColumnBlob(3), (*s)->ColumnText(4)});
  });
  if (!rig) return Unexpected(rig.error());
  if (!*rig) return Unexpected(Status::NotFound(fmt::format("no rig '{}'", id), "id"));
  return std::move(**rig);
}

Result<std::vector<RigInfo>> Store::ListRigs() {
  return Read<std::vector<RigInfo>>([](Connection& c) -> Result<std::vector<RigInfo>> {
    auto s = c.Prepare("SELECT id, name, format, created_at, length(data) FROM rigs ORDER BY id");
    if (!s) return Unexpected(s.error());
    std::vector<RigInfo> out;
    for (;;) {
      auto row = (*s)->Step();
      if (!row) return Unexpected(row.error());
      if (!*row) break;
      out.push_back(RigInfo{(*s)->ColumnText(0), (*s)->ColumnText(1), (*s)->ColumnText(2),
                            (*s)->ColumnText(3), (*s)->ColumnInt(4)});
    }
    return out;
  });
}

Status Store::DeleteRig(const std::string& id) {
  auto deleted = writer_->Run<bool>([id](Connection& c) -> Result<bool> {
    auto s = c.Prepare("DELETE FROM rigs WHERE id = ?1");
    if (!s) return Unexpected(s.error());
    (*s)->Bind(1, id);
    if (Status st = (*s)->Run(); !st.ok()) return Unexpected(st);
    return c.changes() > 0;
  });
  if (!deleted) return deleted.error();
  if (!*deleted) return Status::NotFound(fmt::format("no rig '{}'", id), "id");
  return Status::Ok();
}

GroupCommitStats Store::writer_stats() const { return writer_->stats(); }

}  // namespace smiled::server::storage
