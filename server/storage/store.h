// server/storage/store.h — smiled's durable state: faces, survey responses with their
// per-face aggregates, model versions and rigs, in one SQLite database (DESIGN §7).
//
// Usage:
//   StoreOptions opts;  opts.path = "/var/lib/smiled/smiled.db";
//   auto store = Store::Open(opts);            // checks identity, migrates, starts writer
//   if (!store) { log(store.error().ToString()); return 1; }
//   auto r = (*store)->InsertResponses(batch);  // returns after COMMIT
//   ...
//   (*store)->Close();                          // drains writes, checkpoints, closes
//
// Writes go through one writer thread (GroupCommitWriter, group commit: concurrent callers
// share one transaction, each caller's batch all-or-nothing through a SAVEPOINT) and
// return only after the COMMIT that holds them. Reads use a small pool of read-only
// connections and see the last committed state (WAL snapshot isolation); a multi-query
// read (snapshot, face listing) runs in one read transaction.
//
// Errors (smiled::Status):
//   kInvalidArgument   a caller error the store can name (unknown face, empty id), with a
//                      field path ("responses[3].face_id")
//   kAlreadyExists     same response id with different content; model version taken
//   kNotFound          Get* of a missing id
//   kUnavailable       storage fault: disk full, I/O error, read-only file or directory,
//                      database busy, store shut down. Nothing of the call was stored.
//                      The write queue is full: kUnavailable too (retry later).
//   kDataLoss          the file is not a smiled database, or is corrupt (at open)
//   kFailedPrecondition the schema is newer than this binary (at open), or migrations are
//                      pending and StoreOptions::migrate is false
//
// Thread-safety: every method except Close() may be called concurrently from any thread.
// Close() must be called once no other call is in flight (the destructor calls it).
#ifndef SMILED_SERVER_STORAGE_STORE_H_
#define SMILED_SERVER_STORAGE_STORE_H_

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "server/storage/group_commit.h"
#include "server/storage/migrations.h"
#include "server/storage/rfc3339.h"  // FormatRfc3339 (store timestamps)
#include "server/storage/sqlite.h"
#include "server/storage/types.h"
#include "smiled/status.h"

namespace smiled::server::storage {

// PRAGMA synchronous of the write connection (WAL mode).
enum class Synchronous {
  // The WAL is fsynced at every commit: an acknowledged write survives a process crash
  // (kill -9), an OS crash and power loss. The default.
  kFull,
  // The WAL is fsynced only at checkpoints: an acknowledged write survives a process crash
  // (kill -9), but the last transactions may be lost on an OS crash or power loss (the
  // database stays consistent). Faster ingest.
  kNormal,
  // FULL, and SQLite also syncs the directory where it matters (rollback journals; in WAL
  // mode as durable as FULL). For file systems where that is wanted belt and braces.
  kExtra,
};
std::string_view SynchronousName(Synchronous s);  // "FULL", "NORMAL", "EXTRA"
// FULL, NORMAL or EXTRA in any case. Errors: kInvalidArgument naming the accepted values.
Result<Synchronous> ParseSynchronous(std::string_view text);

struct StoreOptions {
  // The database file. Its directory must exist and be writable (WAL needs the -wal and
  // -shm files beside it). Created if absent.
  std::string path;
  Synchronous synchronous = Synchronous::kFull;
  // How long a connection waits for a lock held by another process before kUnavailable.
  int busy_timeout_ms = 5000;
  // Read connections kept open at most; readers wait when all are in use.
  int max_readers = 4;
  // Group commit limits (see group_commit.h).
  std::size_t max_queued_jobs = 10000;
  std::size_t max_jobs_per_transaction = 1000;
  // Apply pending migrations at open. false: refuse an out-of-date schema with
  // kFailedPrecondition ("run `smiled migrate`").
  bool migrate = true;
  // Run PRAGMA quick_check at open and refuse a corrupt file (reads the whole file; a
  // million responses take well under a second).
  bool quick_check = true;
  // If > 0, PRAGMA max_page_count for the writer: the database may not grow beyond this
  // many pages (4 KiB each) and writes that would answer kUnavailable (SQLITE_FULL), as
  // on a full disk. A quota for operators; tests use it to simulate a full disk.
  std::int64_t max_page_count = 0;
  // The clock for created_at/updated_at/received_at. Empty: the system clock.
  std::function<std::chrono::system_clock::time_point()> clock;

  // Errors (kInvalidArgument): empty path, non-positive busy_timeout_ms or max_readers,
  // zero queue limits, negative max_page_count.
  Status Validate() const;
};

// What a finished open found and did (for logs and `smiled migrate`).
struct OpenReport {
  bool created = false;  // the database was new (empty) at open
  MigrationReport migrations;
};

class Store {
 public:
  // Opens (creating if absent) the database at options.path: refuses foreign, corrupt or
  // newer files without modifying them, applies pending migrations (each in its own
  // transaction), sets WAL + synchronous + foreign_keys + busy_timeout, and starts the
  // writer thread. Errors: see the top of this file.
  static Result<std::unique_ptr<Store>> Open(StoreOptions options);

  ~Store();  // Close()
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  // Drains queued writes, stops the writer, checkpoints the WAL and closes all
  // connections. Idempotent. Calls made afterwards answer kUnavailable.
  void Close();

  const OpenReport& open_report() const { return open_report_; }
  // The database's lineage id (meta 'lineage', migrations/0003_lineage.sql): 32 hex digits
  // made when the database was created, the same for its whole life. Replicas compare it.
  const std::string& lineage() const { return lineage_; }
  const StoreOptions& options() const { return options_; }

  // ---- faces ------------------------------------------------------------------------

  // Inserts or replaces (label, features) of each face, all-or-nothing. New faces start
  // with an empty aggregate. Errors: kInvalidArgument for an empty id or non-finite
  // feature ("faces[i].features.dental_show"); storage faults.
  Result<UpsertFacesResult> UpsertFaces(std::vector<Face> faces);
  // The face and its aggregate. Errors: kNotFound.
  Result<FaceWithAggregate> GetFace(const std::string& id);
  // Every face with its aggregate, ordered by id.
  Result<std::vector<FaceWithAggregate>> ListFaces();
  // The ids of `ids` that are not stored faces, in the order given, each once. A read:
  // InsertResponses checks again inside its transaction.
  Result<std::vector<std::string>> MissingFaces(std::vector<std::string> ids);

  // ---- responses --------------------------------------------------------------------

  // Stores a batch of responses, all-or-nothing, and updates the faces' aggregates in the
  // same transaction. Ids are compared and stored in lower case (UUIDs are
  // case-insensitive). Idempotent: an id already stored with the same content (face_id,
  // participant_id, quality, intent, created_at as an instant, shown_ms) counts as a
  // duplicate and changes nothing; with different content the whole batch fails with
  // kAlreadyExists naming the first "responses[i].id", and `*conflicts` (if given) lists
  // every conflicting item. One rating per (participant_id, face_id) (issue 15): an item
  // with a new id for a pair that already has a response (stored, or earlier in the batch)
  // fails the batch with kAlreadyExists naming "responses[i].face_id", listed in
  // `*conflicts` with `rated_by` (a replay of the stored id itself stays a duplicate; pairs
  // rated twice before this rule are kept as they are). Errors: kInvalidArgument
  // "responses[i].face_id" for an
  // unknown face, "responses[i].id" for an empty id, "responses[i].quality" beyond ±10^6
  // (the exact sums must not overflow), "responses[i].shown_ms" if negative; storage
  // faults (nothing stored). Value ranges (quality scale, intent set, UUID and date
  // syntax) are the caller's to validate.
  // Returns after the COMMIT holding the batch (durable per StoreOptions::synchronous).
  Result<InsertResponsesResult> InsertResponses(std::vector<Response> responses,
                                                std::vector<ResponseConflict>* conflicts = nullptr);

  // The least-rated face (fewest responses; ties: smallest id) that `participant_id` has
  // not rated yet; nullopt when none is left (or there are no faces).
  Result<std::optional<FaceWithAggregate>> SurveyNext(const std::string& participant_id);
  // The next `limit` (>= 1) faces in that order, read in one transaction: the first is
  // SurveyNext's; fewer (or none) when fewer are left.
  Result<std::vector<FaceWithAggregate>> SurveyNextFaces(const std::string& participant_id,
                                                         int limit);

  // The faces of one survey hand-out, read in one transaction: those of `first` that
  // `participant_id` has not rated (in that order), then SurveyNextFaces' order, skipping
  // `excluded`, `limit` (>= 1) faces at most; and how many faces the participant has not
  // rated (`remaining`, handed out or not). Cost: a COUNT in SQLite, one indexed lookup per
  // id of `first`, the order's first `limit` + |excluded| ids, then `limit` faces.
  Result<SurveyNextResult> SurveyNextFor(const std::string& participant_id, int limit,
                                         const std::vector<std::string>& first,
                                         const std::set<std::string>& excluded);

  // Every face, which of them `participant_id` has not rated (in SurveyNextFaces' order)
  // and how many responses the participant has, read in one transaction (the adaptive
  // survey, DESIGN §12).
  Result<SurveyCandidates> ReadSurveyCandidates(const std::string& participant_id);
  // Creates the adaptive stimulus of `request` in one write transaction, after checking
  // there the distance to every stored face and the bound of adaptive faces; so two
  // concurrent calls never create two faces closer than min_distance, nor more than
  // max_faces adaptive ones. Errors: as UpsertFaces; kInvalidArgument ("distance") when
  // the request has no distance function.
  Result<AdaptiveFaceResult> CreateAdaptiveFace(AdaptiveFaceRequest request);

  Result<Counts> GetCounts();

  // ---- trainer ----------------------------------------------------------------------

  // Every face with its aggregate, the response total and the data fingerprint, read in
  // one transaction. Cost O(faces): raw responses are not read.
  Result<TrainingSnapshot> ReadTrainingSnapshot();
  // The fingerprint ReadTrainingSnapshot() would return now: equal fingerprints mean the
  // trainer input (face ids, features, per-face n and exact score sums) is unchanged, so
  // a retrain can be skipped. "v1-r<responses>-<16 hex digits>".
  Result<std::string> DataFingerprint();

  // ---- models -----------------------------------------------------------------------

  // Persists a model version. version 0: the next version (max + 1) is assigned;
  // otherwise that version is used (kAlreadyExists if taken). created_at empty: now.
  // Returns the version stored.
  Result<std::int64_t> SaveModel(ModelRecord model);
  // The highest version, or nullopt if none was saved.
  Result<std::optional<ModelRecord>> LatestModel();
  // Errors: kNotFound.
  Result<ModelRecord> GetModel(std::int64_t version);
  // All versions, ascending, without their documents.
  Result<std::vector<ModelInfo>> ListModels();

  // ---- rigs -------------------------------------------------------------------------

  // Inserts or replaces a rig by id. Returns true if it was new. Errors: kInvalidArgument
  // for an empty id; storage faults.
  Result<bool> PutRig(Rig rig);
  // The rig stored under rig.id after inserting `rig` unless one exists (then it is kept
  // unchanged), read in the same write transaction: a concurrent DeleteRig runs wholly
  // before or after, so the answer is always a row. `created` is true if it was new.
  // `asset`, when given (its rig_id = rig.id), is kept in the same transaction unless the
  // rig has one (PutRigAsset's rule). Errors: kInvalidArgument for an empty id; storage
  // faults.
  struct FoundOrPutRig {
    Rig rig;
    bool created = false;
  };
  Result<FoundOrPutRig> FindOrPutRig(Rig rig, const RigAsset* asset = nullptr);
  // Errors: kNotFound.
  Result<Rig> GetRig(const std::string& id);
  // All rigs, ordered by id, without their payloads.
  Result<std::vector<RigInfo>> ListRigs();
  // Errors: kNotFound.
  Status DeleteRig(const std::string& id);
  // Keeps the GLB of rig asset.rig_id unless it has one (the first upload's stays).
  // Returns true if stored. Errors: kNotFound when there is no such rig; storage faults.
  Result<bool> PutRigAsset(RigAsset asset);
  // The GLB of a rig; nullopt when it has none (registered from JSON, or from a GLB before
  // assets were kept). Errors: kNotFound when there is no such rig (deleted since it was
  // looked up); storage faults.
  Result<std::optional<RigAsset>> GetRigAsset(const std::string& rig_id);

  // ---- observability ------------------------------------------------------------------

  // Group commit counters (transactions < jobs under concurrency).
  GroupCommitStats writer_stats() const;

 private:
  class ReaderPool;
  Store(StoreOptions options, OpenReport report, std::unique_ptr<GroupCommitWriter> writer,
        std::unique_ptr<ReaderPool> readers);

  std::string Now() const;
  // Runs `fn` on a pooled read connection inside one read transaction.
  template <typename T>
  Result<T> Read(const std::function<Result<T>(Connection&)>& fn);

  StoreOptions options_;
  OpenReport open_report_;
  std::string lineage_;                        // set once by Open()
  std::unique_ptr<GroupCommitWriter> writer_;  // thread-safe itself
  std::unique_ptr<ReaderPool> readers_;        // thread-safe itself
  std::mutex close_mu_;
  bool closed_ = false;  // GUARDED_BY(close_mu_)
};

// `smiled migrate`: opens the database with `options` (migrate forced on), applies
// pending migrations and closes it again. Same errors as Store::Open.
Result<OpenReport> MigrateDatabase(StoreOptions options);

}  // namespace smiled::server::storage

#endif  // SMILED_SERVER_STORAGE_STORE_H_
