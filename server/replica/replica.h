// server/replica/replica.h — a stateless replica's model feed (DESIGN §10). A replica
// opens no database: it polls its primary's GET /v1/model for the serving version, fetches
// that version's immutable snapshot from GET /v1/model/versions/{v} (If-None-Match with the
// ETag of a snapshot it already rejected, so a broken document is not downloaded again),
// rebuilds it with ParseModelDocument + Model::Create and publishes it into the
// ModelRegistry the generation routes read.
//
// Failure never unpublishes: a primary that is down, slow or answering garbage, or a
// snapshot that does not rebuild, leaves the last good model serving; it is logged at
// warn and retried with exponential backoff (poll, 2·poll, 4·poll, ... max_backoff), and
// reported by status() (GET /readyz "replica") and the smiled_replica_* metrics.
//
// The primary's database is followed by its lineage id (GET /v1/model "replication";
// api/replication.h). A replica that sees another lineage than the one it synced from, or
// another fingerprint at the version it serves, holds versions of a database its primary
// no longer has (the primary was replaced on the same address: a lost volume, a restore, a
// failover). It then drops every version it holds and its cached rigs, serves the new
// primary's snapshot alone (ModelRegistry::ReplaceAll), logs a warning and reports the
// resync in status() ("last_resync"). Every snapshot must carry the lineage of the poll
// that asked for it (X-Smiled-Lineage), pinned versions included.
//
// Rigs (DESIGN §14): FetchRig() is the replica's RigCache fetcher (the primary's
// GET /v1/rigs/{id}?include=content); when the primary's rig-set version changes (a rig
// was deleted) the cached rigs are dropped, so a deleted rig is not served after the poll.
//
// Thread-safety: every public method may be called from any thread. The poll thread is
// the only writer of the sync state (guarded by mu_); FetchVersion runs on request
// threads and touches only the (thread-safe) client.
#ifndef SMILED_SERVER_REPLICA_REPLICA_H_
#define SMILED_SERVER_REPLICA_REPLICA_H_

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "server/model/clock.h"
#include "server/model/model_registry.h"
#include "server/replica/primary_client.h"
#include "server/rigs/rig_cache.h"
#include "smiled/status.h"

namespace smiled::server {

class Metrics;
class Counter;
class Gauge;

struct ReplicaOptions {
  PrimaryClientOptions primary;                  // base URL, token, per-request timeout
  std::chrono::milliseconds poll{5000};          // between checks while in sync
  std::chrono::milliseconds max_backoff{60000};  // longest wait after repeated failures

  // poll >= 1 ms, max_backoff >= poll.
  Status Validate() const;
};

// What GET /readyz reports as "replica".
struct ReplicaStatus {
  std::string primary;               // the base URL
  std::string state;                 // "waiting" (no model yet), "synced", "stale"
  std::int64_t serving_version = 0;  // 0 = none yet
  std::int64_t primary_version = 0;  // the primary's serving version at the last answer
  std::string last_sync_at;          // RFC 3339 of the last successful check; "" = never
  std::string last_error;            // why the last check failed; "" when it did not
  int consecutive_failures = 0;
  std::string lineage;         // the primary database's lineage id followed; "" = not known yet
  std::string rig_set;         // the primary's rig-set version at the last check
  int resyncs = 0;             // times everything held was dropped for a new lineage/fingerprint
  std::string last_resync_at;  // RFC 3339; "" = never
  std::string last_resync_reason;  // e.g. "lineage changed (a -> b); resynced"
};

class Replica {
 public:
  // `models` (and `rigs`, which may be null) must outlive the replica; `metrics` may be
  // null; `clock` stamps last_sync_at.
  Replica(ReplicaOptions options, std::unique_ptr<PrimaryClient> client, ModelRegistry& models,
          std::shared_ptr<Metrics> metrics, WallClock clock = SystemClock(),
          RigCache* rigs = nullptr);
  ~Replica();  // Stop()
  Replica(const Replica&) = delete;
  Replica& operator=(const Replica&) = delete;

  // Starts the poll thread (its first check runs at once). Call at most once.
  void Start();
  // Stops and joins the poll thread; idempotent.
  void Stop();

  // One check, as the poll thread does it: Ok when the served model is the primary's
  // serving version (possibly just published). Errors: Unavailable (the primary did not
  // answer, or has no model), DataLoss (its snapshot does not rebuild). The served model
  // is never removed.
  Status SyncOnce();

  // The document text of version `v` from the primary (the registry's VersionLoader:
  // model_version pinning of versions this replica does not hold). Errors: NotFound when
  // the primary has no such version; Unavailable otherwise.
  Result<std::string> FetchVersion(std::int64_t v) const;

  // The stored record of rig `id` from the primary (the RigCache fetcher; the cache checks
  // that its content hashes to the id). Errors: NotFound when the primary has no such rig;
  // Unavailable when it cannot be asked or refuses the replica's token.
  Result<storage::Rig> FetchRig(const std::string& id) const;

  ReplicaStatus status() const;
  // The lineage followed ("" before the first check): part of the snapshots' ETags.
  std::string lineage() const;
  const std::string& primary() const { return client_->base_url(); }

 private:
  // What GET /v1/model says.
  struct PrimaryState {
    std::int64_t version = 0;
    std::string fingerprint;
    std::string lineage;  // "" from a primary that publishes none (an earlier release)
    std::string rig_set;
  };
  Result<PrimaryState> Poll() const;
  // Why what is held cannot be the primary's ("" = it can).
  std::string ResyncReason(const PrimaryState& p) const;
  // Fetches and rebuilds snapshot `v` of lineage `lineage`; publishes it, or with
  // `replace_all` serves it alone (dropping every version and rig held).
  Status Fetch(std::int64_t v, const std::string& lineage, bool replace_all);
  void FollowRigSet(const std::string& rig_set);
  void Loop();
  std::chrono::milliseconds NextDelay(int failures) const;

  const ReplicaOptions options_;
  const std::unique_ptr<PrimaryClient> client_;
  ModelRegistry& models_;
  RigCache* const rigs_;
  const WallClock clock_;

  mutable std::mutex mu_;
  std::condition_variable wake_;
  bool stop_ = false;                  // GUARDED_BY(mu_)
  ReplicaStatus status_;               // GUARDED_BY(mu_)
  std::int64_t rejected_version_ = 0;  // GUARDED_BY(mu_): a snapshot that did not rebuild
  std::string rejected_etag_;          // GUARDED_BY(mu_)
  std::string rejected_reason_;        // GUARDED_BY(mu_)

  std::shared_ptr<Metrics> metrics_;  // keeps the counters below alive
  Counter* snapshots_ = nullptr;
  Counter* failures_ = nullptr;
  Counter* resyncs_ = nullptr;
  Gauge* primary_up_ = nullptr;

  std::thread thread_;  // last: runs Loop()
};

}  // namespace smiled::server

#endif  // SMILED_SERVER_REPLICA_REPLICA_H_
