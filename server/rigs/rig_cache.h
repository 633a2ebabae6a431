// server/rigs/rig_cache.h — registered rigs (DESIGN §5, §6): stored in SQLite through
// storage::Store, parsed once into core's smiled::Rig and kept in a bounded LRU cache of
// shared_ptr<const Rig>, reloaded from the store on a miss (so the cache survives
// restarts by construction and holds nothing the store does not).
//
// Every rig is stored as its compact JSON (smiled::WriteCompactRig), whatever it was
// uploaded as; `format` keeps the upload's format name ("json" or "glb"), so a reload never
// needs the GLB again. The rig served — before and after a restart alike — is the one
// parsed back from that stored text, so answers do not depend on cache state.
//
// Rig ids are content addressed: "rig_" + the first 60 hex digits (240 bits) of the
// SHA-256 (OpenSSL libcrypto) of the format name, a newline and the compact JSON, so that
// replicas can fetch rigs by id without two contents ever sharing one (a collision needs
// ~2^120 hashes; the contract's RigId allows 64 characters, hence 60 digits, not 64).
// Registering identical content again finds the existing rig. Rigs stored by earlier
// releases keep their ids ("rig_" + 16 hex digits of FNV-1a 64): they are served, solved
// and deleted by those ids, and an upload of their content finds them.
//
// On a replica (DESIGN §14) the cache has no store: a miss fetches the rig's stored record
// from the primary (a RigFetcher: GET /v1/rigs/{id}?include=content) and keeps it only when
// its content hashes to the id asked for (RigCache::CheckContentId), so a primary, proxy
// or cache answering the wrong bytes is refused, never served under that id. Registering,
// listing and deleting stay with the primary (FailedPrecondition here). The primary's
// set_version() changes on every delete; a replica that sees it change calls Clear().
//
// Memory: the byte bound (RigCacheOptions::max_bytes) is charged for what is held: each
// cached rig's estimate (RigBytes) and each idle smile solver its pool keeps (issue 17;
// solver_pool.h: the cache is the Budget of its rigs' pools). When a rig or a returned
// solver would take the total past the bound, idle solvers of the least recently used rigs
// are dropped first; then, for a rig, rigs are evicted, least recently used first (a
// returned solver never evicts a rig: it is dropped when idle solvers cannot make room).
// bytes() never exceeds the bound. A rig in use by a request stays valid after eviction
// (shared_ptr), its pool detached: it keeps no solver again.
//
// Thread-safety: every member function may be called concurrently from any thread. The
// cache map and LRU list are guarded by *mu_, a lock the cache shares with its rigs'
// solver pools; loads from the store (or the primary) and parsing run outside the lock. Concurrent
// misses of one id make one load (single flight: the first caller loads, the others wait for its
// result). A Delete() or Clear() that races a concurrent miss never lets the rig back in (an epoch
// counter, bumped on every delete and clear, invalidates loads that started before it).
#ifndef SMILED_SERVER_RIGS_RIG_CACHE_H_
#define SMILED_SERVER_RIGS_RIG_CACHE_H_

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <future>
#include <list>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "server/rigs/solver_pool.h"
#include "server/storage/store.h"
#include "server/storage/types.h"
#include "smiled/features.h"
#include "smiled/rig.h"
#include "smiled/status.h"

namespace smiled::server {

class Counter;
class Metrics;

// The 64 lower-case hex digits of the SHA-256 of `bytes` (OpenSSL EVP). Errors: Internal
// when libcrypto fails (out of memory).
Result<std::string> Sha256Hex(std::string_view bytes);

// A registered rig as the routes serve it. Immutable once built (but for its solver pool).
struct RegisteredRig {
  std::string id;
  std::string name;
  std::string format;      // "json" | "glb": what it was uploaded as
  std::string created_at;  // RFC 3339 UTC, set by the store
  std::shared_ptr<const Rig> rig;
  FeatureVector neutral = FeatureVector::Zero();  // features at all weights 0
  // Default smile solvers built for this rig by earlier requests (solver_pool.h; set by the
  // cache, may be null); the only part that changes, behind its own lock, and never what an
  // answer depends on.
  std::shared_ptr<SmileSolverPool> solvers;
};

struct RigCacheOptions {
  // Bounds of the cache (the store holds any number of rigs): entries, and their memory
  // (each rig's RigCache::RigBytes plus the idle solvers its pool holds, measured).
  std::size_t max_entries = 256;
  std::size_t max_bytes = std::size_t{256} << 20;
};

class RigCache final : private SmileSolverPool::Budget {
 public:
  // The stored record of rig `id` from elsewhere (a replica's primary). Errors: NotFound
  // when it has no such rig; Unavailable (or another code) when it cannot answer now.
  using RigFetcher = std::function<Result<storage::Rig>(const std::string& id)>;

  // A primary's cache, over its store.
  RigCache(storage::Store& store, std::shared_ptr<Metrics> metrics, RigCacheOptions options = {});
  // A replica's cache: misses go to `fetch`; nothing is stored.
  RigCache(RigFetcher fetch, std::shared_ptr<Metrics> metrics, RigCacheOptions options = {});
  RigCache(const RigCache&) = delete;
  RigCache& operator=(const RigCache&) = delete;
  // Detaches the pools of the rigs it holds (requests may still hold those rigs).
  ~RigCache() override;

  // Hex digits of SHA-256 in a rig id.
  static constexpr std::size_t kRigIdHexDigits = 60;
  // The id a rig of this content and format gets ("rig_" + kRigIdHexDigits hex digits).
  // Errors: Internal (libcrypto out of memory).
  static Result<std::string> RigId(std::string_view format, std::string_view compact_json);
  // The id earlier releases gave it ("rig_" + 16 hex digits of FNV-1a 64); read only.
  static std::string LegacyRigId(std::string_view format, std::string_view compact_json);
  // Whether `record.data` (with its format) hashes to `record.id`, by the id's own scheme
  // (SHA-256, or FNV-1a 64 for a legacy id). Errors: DataLoss naming both ids.
  static Status CheckContentId(const storage::Rig& record);

  struct Registered {
    std::shared_ptr<const RegisteredRig> rig;
    bool created = false;  // false: identical content was registered before
  };
  // Registers `rig` (uploaded as `format`). Errors: InvalidArgument naming the field when
  // ValidateRig fails or the neutral features are undefined (degenerate geometry);
  // storage faults (Unavailable). `asset` (optional: the uploaded GLB, its rig_id ignored)
  // is stored with a new rig in the same transaction, so no reader sees the rig without
  // it; an existing rig gets it unless it has one (the first upload's stays).
  Result<Registered> Register(const Rig& rig, std::string_view format,
                              const storage::RigAsset* asset = nullptr);

  // The rig with this id, from the cache or the store. Errors: NotFound; DataLoss when
  // the stored payload does not parse; storage faults.
  Result<std::shared_ptr<const RegisteredRig>> Get(const std::string& id);

  // Every stored rig, ordered by id (loaded through the cache for its blendshape count).
  Result<std::vector<std::shared_ptr<const RegisteredRig>>> List();

  // Removes the rig from the store and the cache. Errors: NotFound; storage faults.
  Status Delete(const std::string& id);

  // Whether rigs come from a primary (a replica's cache), not a store.
  bool remote() const { return store_ == nullptr; }

  // Drops every cached rig (they are loaded again on demand).
  void Clear();

  // Changes whenever a rig is deleted (and with every process start): "<boot id>-<deletes>".
  std::string set_version() const;

  // Rigs currently cached, and the bytes charged for them: their RigBytes and their pools'
  // idle solvers (bounded by max_bytes); solver_bytes() is the second part.
  std::size_t size() const;
  std::size_t bytes() const;
  std::size_t solver_bytes() const;

  // The estimate a cached rig is charged (before any solver): control points ×
  // (blendshapes + correctives + 1) × 24 bytes, its names and 256.
  static std::size_t RigBytes(const Rig& rig);

 private:
  struct Slot {
    std::shared_ptr<const RegisteredRig> rig;
    std::size_t bytes = 0;                 // RigBytes (its pool's solvers in solver_bytes_)
    std::list<std::string>::iterator lru;  // position in lru_
  };
  using Slots = std::unordered_map<std::string, Slot>;

  RigCache(storage::Store* store, RigFetcher fetch, std::shared_ptr<Metrics> metrics,
           RigCacheOptions options);
  // The rig of this content already registered (under `id` or its legacy id), if any.
  Result<std::optional<Registered>> FindExisting(std::string_view format, const std::string& text,
                                                 const std::string& id);
  // Parses a stored record into a RegisteredRig (its solver pool on this cache's lock).
  Result<std::shared_ptr<const RegisteredRig>> Build(const storage::Rig& record) const;
  using Loaded = Result<std::shared_ptr<const RegisteredRig>>;
  // Loads, checks, builds and inserts one rig (the leader of a single flight).
  Loaded Load(const std::string& id, std::uint64_t epoch);
  // Inserts unless a delete happened since `epoch`; evicts down to the bounds.
  void Insert(const std::shared_ptr<const RegisteredRig>& rig, std::uint64_t epoch);
  std::shared_ptr<const RegisteredRig> Lookup(const std::string& id);
  // Drops `id` from the cache and bumps the epoch.
  void Evict(const std::string& id);

  // With *mu_ held. Removes a slot: detaches its pool (its idle solvers into `dropped`)
  // and subtracts its bytes. Drops idle solvers, least recently used rigs first, until
  // `more` bytes fit under the bound or none is left.
  void RemoveLocked(Slots::iterator slot, SmileSolverPool::Dropped* dropped);
  void TrimIdleLocked(std::size_t more, SmileSolverPool::Dropped* dropped);
  // SmileSolverPool::Budget, with *mu_ held (the pools' lock).
  bool ChargeLocked(std::size_t bytes, SmileSolverPool::Dropped* dropped) override;
  void RefundLocked(std::size_t bytes) override;

  storage::Store* const store_;  // null on a replica
  const RigFetcher fetch_;       // empty on a primary
  const RigCacheOptions options_;
  const std::string boot_id_;  // random, per process: part of set_version()
  std::atomic<std::uint64_t> deletes_{0};
  Counter* fetches_ = nullptr;        // a replica's loads from its primary
  Counter* refused_ = nullptr;        // ... whose content did not hash to the id
  std::shared_ptr<Metrics> metrics_;  // keeps the counters alive

  // Shared with the solver pools of the rigs this cache builds (they may outlive it).
  const std::shared_ptr<std::mutex> mu_;
  Slots slots_;                   // GUARDED_BY(*mu_)
  std::list<std::string> lru_;    // GUARDED_BY(*mu_), most recent first
  std::size_t bytes_ = 0;         // GUARDED_BY(*mu_): Σ slot bytes + solver_bytes_
  std::size_t solver_bytes_ = 0;  // GUARDED_BY(*mu_): idle solvers of attached pools
  std::uint64_t epoch_ = 0;       // GUARDED_BY(*mu_), bumped by Delete/Clear
  std::unordered_map<std::string, std::shared_future<Loaded>> flights_;  // GUARDED_BY(*mu_)
  // slots_.size(), shared with the metrics gauge callback (which may outlive the cache).
  std::shared_ptr<std::atomic<std::size_t>> cached_;
};

}  // namespace smiled::server

#endif  // SMILED_SERVER_RIGS_RIG_CACHE_H_
