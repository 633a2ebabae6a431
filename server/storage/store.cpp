// Store: options, the reader pool, open/close, and the public methods, each a thin
// wrapper that runs a job of store_jobs.h on the writer or a pooled reader.
#include "server/storage/store.h"

#include <unistd.h>

#include <cctype>
#include <cerrno>

#include <sqlite3.h>

#include <filesystem>
#include <system_error>
#include <utility>

#include <fmt/format.h>

#include "server/storage/store_jobs.h"

namespace smiled::server::storage {

namespace {

using jobs::ExecCached;

// Prefixes a storage fault's message with what was being done; other statuses unchanged.
Status Context(Status st, std::string_view what) {
  if (st.ok()) return st;
  return Status(st.code(), fmt::format("{}: {}", what, st.message()), st.field());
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

// Refuses a path smiled cannot use before SQLite sees it: a missing directory, a
// directory, a foreign file header, a directory that cannot be written.
Status CheckDatabasePath(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path parent = fs::absolute(fs::path(path), ec).parent_path();
  if (!parent.empty() && !fs::is_directory(parent, ec)) {
    return Status::Unavailable(fmt::format(
        "cannot open database '{}': the directory '{}' does not exist", path, parent.string()));
  }
  if (fs::is_directory(fs::path(path), ec)) {
    return Status::Unavailable(fmt::format("cannot open database '{}': it is a directory", path));
  }
  if (Status st = CheckFileHeader(path); !st.ok()) return st;
  // WAL needs the -wal and -shm files beside the database: say so plainly when the
  // directory cannot be written (a read-only mount stops root too; access() reports it).
  const fs::path dir = parent.empty() ? fs::path(".") : parent;
  if (::access(dir.c_str(), W_OK) != 0 && (errno == EROFS || errno == EACCES)) {
    return Status::Unavailable(fmt::format(
        "cannot open database '{}': the directory '{}' is {}; smiled writes the database "
        "and its -wal/-shm files there",
        path, dir.string(), errno == EROFS ? "on a read-only filesystem" : "not writable"));
  }
  return Status::Ok();
}

// WAL, synchronous and foreign keys on the writer; fails if WAL cannot be enabled.
Status ConfigureWriter(Connection& w, const StoreOptions& options) {
  const std::string& path = options.path;
  auto mode = w.QueryText("PRAGMA journal_mode = WAL");
  if (!mode) return Context(mode.error(), fmt::format("cannot enable WAL on '{}'", path));
  if (!*mode || **mode != "wal") {
    return Status::Unavailable(fmt::format(
        "cannot enable WAL on '{}' (journal_mode stays '{}'); is the directory writable?", path,
        mode->value_or("")));
  }
  return w.Exec(fmt::format("PRAGMA synchronous = {}; PRAGMA foreign_keys = ON;",
                            SynchronousName(options.synchronous)));
}

// Applies pending migrations (or refuses them when options.migrate is false) and the
// page quota; fills report->migrations.
Status MigrateWriter(Connection& w, const StoreOptions& options, std::int64_t user_version,
                     OpenReport* report) {
  const std::int64_t latest = LatestSchemaVersion();
  if (user_version < latest) {
    if (!options.migrate) {
      return Status::FailedPrecondition(fmt::format(
          "database '{}' has schema version {} but this smiled needs {}: run `smiled migrate`",
          options.path, user_version, latest));
    }
    auto migrated = ApplyMigrations(w);
    if (!migrated) return migrated.error();
    report->migrations = *migrated;
  } else {
    report->migrations.from_version = report->migrations.to_version = user_version;
  }
  if (options.max_page_count > 0) {
    return w.Exec(fmt::format("PRAGMA max_page_count = {}", options.max_page_count));
  }
  return Status::Ok();
}

// The writer connection, checked, configured and migrated.
Result<std::unique_ptr<Connection>> OpenWriter(const StoreOptions& options, OpenReport* report) {
  auto writer =
      OpenConfigured(options, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, /*writer=*/true);
  if (!writer) return Unexpected(writer.error());
  Connection& w = **writer;
  if (w.read_only()) {
    return Unexpected(Status::Unavailable(fmt::format(
        "database '{}' is read-only (file permissions or a read-only mount); smiled needs to "
        "write it",
        options.path)));
  }
  // Re-check on the writer (the file may have changed between the two opens).
  auto state = CheckDatabaseIdentity(w, /*quick_check=*/false);
  if (!state) return Unexpected(state.error());
  if (Status st = ConfigureWriter(w, options); !st.ok()) return Unexpected(st);
  if (Status st = MigrateWriter(w, options, state->user_version, report); !st.ok()) {
    return Unexpected(st);
  }
  return writer;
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
  if (Status st = CheckDatabasePath(options.path); !st.ok()) return Unexpected(st);
  OpenReport report;
  report.created = true;
  std::error_code ec;
  namespace fs = std::filesystem;
  if (fs::exists(options.path, ec) && fs::file_size(options.path, ec) > 0 && !ec) {
    // Identity first, on a read-only connection: a refused file is never written to.
    auto probe = OpenConfigured(options, SQLITE_OPEN_READONLY, /*writer=*/false);
    if (!probe) return Unexpected(probe.error());
    auto state = CheckDatabaseIdentity(**probe, options.quick_check);
    if (!state) return Unexpected(state.error());
    report.created = state->fresh;
  }
  auto writer_conn = OpenWriter(options, &report);
  if (!writer_conn) return Unexpected(writer_conn.error());

  auto store =
      std::unique_ptr<Store>(new Store(std::move(options), std::move(report), nullptr, nullptr));
  if (store->open_report_.created) {
    // Best effort (a full quota must not stop the open): when and by what it was made.
    (void)(*writer_conn)
        ->Exec(fmt::format("INSERT OR IGNORE INTO meta (key, value) VALUES ('created_at', "
                           "'{}'), ('created_by', 'smiled {}')",
                           store->Now(), SMILED_VERSION));
  }
  auto lineage = (*writer_conn)->QueryText("SELECT value FROM meta WHERE key = 'lineage'");
  if (!lineage) return Unexpected(lineage.error());
  if (!*lineage || (*lineage)->empty()) {
    return Unexpected(Status::DataLoss("the database has no lineage id (meta 'lineage')"));
  }
  store->lineage_ = std::move(**lineage);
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
      [batch, now = Now()](Connection& c) { return jobs::UpsertFaces(c, *batch, now); });
}

Result<FaceWithAggregate> Store::GetFace(const std::string& id) {
  auto face =
      Read<std::optional<FaceWithAggregate>>([&](Connection& c) { return jobs::LoadFace(c, id); });
  if (!face) return Unexpected(face.error());
  if (!*face) return Unexpected(Status::NotFound(fmt::format("no face '{}'", id), "id"));
  return std::move(**face);
}

Result<std::vector<FaceWithAggregate>> Store::ListFaces() {
  return Read<std::vector<FaceWithAggregate>>([](Connection& c) { return jobs::LoadFaces(c); });
}

Result<std::vector<std::string>> Store::MissingFaces(std::vector<std::string> ids) {
  return Read<std::vector<std::string>>(
      [&](Connection& c) { return jobs::LoadMissingFaces(c, ids); });
}

// ---- responses ------------------------------------------------------------------------

Result<InsertResponsesResult> Store::InsertResponses(std::vector<Response> responses,
                                                     std::vector<ResponseConflict>* conflicts) {
  auto batch = std::make_shared<const std::vector<Response>>(std::move(responses));
  auto found = std::make_shared<std::vector<ResponseConflict>>();
  auto result = writer_->Run<InsertResponsesResult>([batch, found, now = Now()](Connection& c) {
    return jobs::InsertResponses(c, *batch, now, found.get());
  });
  if (conflicts != nullptr) {
    *conflicts = result || result.error().code() != StatusCode::kAlreadyExists
                     ? std::vector<ResponseConflict>{}
                     : std::move(*found);
  }
  return result;
}

Result<std::optional<FaceWithAggregate>> Store::SurveyNext(const std::string& participant_id) {
  auto faces = SurveyNextFaces(participant_id, 1);
  if (!faces) return Unexpected(faces.error());
  if (faces->empty()) return std::optional<FaceWithAggregate>{};
  return std::optional<FaceWithAggregate>(std::move(faces->front()));
}

Result<std::vector<FaceWithAggregate>> Store::SurveyNextFaces(const std::string& participant_id,
                                                              int limit) {
  if (limit < 1) return Unexpected(Status::InvalidArgument("must be at least 1", "limit"));
  return Read<std::vector<FaceWithAggregate>>(
      [&](Connection& c) { return jobs::LoadSurveyNext(c, participant_id, limit); });
}

Result<SurveyNextResult> Store::SurveyNextFor(const std::string& participant_id, int limit,
                                              const std::vector<std::string>& first,
                                              const std::set<std::string>& excluded) {
  if (limit < 1) return Unexpected(Status::InvalidArgument("must be at least 1", "limit"));
  return Read<SurveyNextResult>([&](Connection& c) {
    return jobs::LoadSurveyNextFor(c, participant_id, limit, first, excluded);
  });
}

Result<SurveyCandidates> Store::ReadSurveyCandidates(const std::string& participant_id) {
  return Read<SurveyCandidates>(
      [&](Connection& c) { return jobs::LoadSurveyCandidates(c, participant_id); });
}

Result<AdaptiveFaceResult> Store::CreateAdaptiveFace(AdaptiveFaceRequest request) {
  if (!request.distance) {
    return Unexpected(Status::InvalidArgument("no distance function", "distance"));
  }
  auto r = std::make_shared<const AdaptiveFaceRequest>(std::move(request));
  return writer_->Run<AdaptiveFaceResult>(
      [r, now = Now()](Connection& c) { return jobs::CreateAdaptiveFace(c, *r, now); });
}

Result<Counts> Store::GetCounts() {
  return Read<Counts>([](Connection& c) { return jobs::LoadCounts(c); });
}

// ---- trainer --------------------------------------------------------------------------

Result<TrainingSnapshot> Store::ReadTrainingSnapshot() {
  return Read<TrainingSnapshot>([](Connection& c) -> Result<TrainingSnapshot> {
    TrainingSnapshot snap;
    auto faces = jobs::LoadFaces(c);
    if (!faces) return Unexpected(faces.error());
    snap.faces = std::move(*faces);
    for (const auto& f : snap.faces) snap.responses += f.aggregate.n;
    snap.fingerprint = jobs::Fingerprint(snap.faces, snap.responses);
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
  return writer_->Run<std::int64_t>([m](Connection& c) { return jobs::SaveModel(c, *m); });
}

Result<std::optional<ModelRecord>> Store::LatestModel() {
  return Read<std::optional<ModelRecord>>([](Connection& c) { return jobs::LoadLatestModel(c); });
}

Result<ModelRecord> Store::GetModel(std::int64_t version) {
  auto model = Read<std::optional<ModelRecord>>(
      [version](Connection& c) { return jobs::LoadModel(c, version); });
  if (!model) return Unexpected(model.error());
  if (!*model) {
    return Unexpected(Status::NotFound(fmt::format("no model version {}", version), "version"));
  }
  return std::move(**model);
}

Result<std::vector<ModelInfo>> Store::ListModels() {
  return Read<std::vector<ModelInfo>>([](Connection& c) { return jobs::LoadModels(c); });
}

// ---- rigs -----------------------------------------------------------------------------

Result<bool> Store::PutRig(Rig rig) {
  if (rig.id.empty()) return Unexpected(Status::InvalidArgument("the rig id is empty", "id"));
  if (rig.created_at.empty()) rig.created_at = Now();
  auto r = std::make_shared<const Rig>(std::move(rig));
  return writer_->Run<bool>([r](Connection& c) { return jobs::PutRig(c, *r); });
}

Result<Store::FoundOrPutRig> Store::FindOrPutRig(Rig rig, const RigAsset* asset) {
  if (rig.id.empty()) return Unexpected(Status::InvalidArgument("the rig id is empty", "id"));
  if (asset != nullptr && asset->rig_id != rig.id) {
    return Unexpected(Status::InvalidArgument("the asset is of another rig", "rig_id"));
  }
  if (rig.created_at.empty()) rig.created_at = Now();
  auto r = std::make_shared<const Rig>(std::move(rig));
  std::shared_ptr<const RigAsset> a;
  if (asset != nullptr) a = std::make_shared<const RigAsset>(*asset);
  return writer_->Run<FoundOrPutRig>([r, a](Connection& c) -> Result<FoundOrPutRig> {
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
    if (a) {
      if (auto kept = jobs::PutRigAsset(c, *a); !kept) return Unexpected(kept.error());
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
  auto rig = Read<std::optional<Rig>>([&](Connection& c) { return jobs::LoadRig(c, id); });
  if (!rig) return Unexpected(rig.error());
  if (!*rig) return Unexpected(Status::NotFound(fmt::format("no rig '{}'", id), "id"));
  return std::move(**rig);
}

Result<std::vector<RigInfo>> Store::ListRigs() {
  return Read<std::vector<RigInfo>>([](Connection& c) { return jobs::LoadRigs(c); });
}

Status Store::DeleteRig(const std::string& id) {
  auto deleted = writer_->Run<bool>([id](Connection& c) { return jobs::DeleteRig(c, id); });
  if (!deleted) return deleted.error();
  if (!*deleted) return Status::NotFound(fmt::format("no rig '{}'", id), "id");
  return Status::Ok();
}

Result<bool> Store::PutRigAsset(RigAsset asset) {
  auto a = std::make_shared<const RigAsset>(std::move(asset));
  return writer_->Run<bool>([a](Connection& c) { return jobs::PutRigAsset(c, *a); });
}

Result<std::optional<RigAsset>> Store::GetRigAsset(const std::string& rig_id) {
  return Read<std::optional<RigAsset>>(
      [&](Connection& c) { return jobs::LoadRigAsset(c, rig_id); });
}

GroupCommitStats Store::writer_stats() const { return writer_->stats(); }

}  // namespace smiled::server::storage
