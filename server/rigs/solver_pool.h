// server/rigs/solver_pool.h — built default smile solvers of one rig, kept for the next
// request (issue 17, "A cheaper runtime call").
//
// Building a SmileSolver (smiled/smile_defaults.h) classifies and looks up every shape name
// of the rig for each stage, validates the rig per stage and allocates each stage's
// workspace. Profiled under wrk (perf record, GET /v1/rigs/{id}/smiles on facecap), that was
// the fixed cost of the rig call: tolower, memcmp and malloc from SmileSolver::Create. A
// solve's answer depends only on the rig, the feature scale and the target (every Solve()
// starts afresh: the same starts, the same seed, workspace written before it is read), so a
// solver built by an earlier request gives bit-identical answers.
//
// One pool per RegisteredRig (rig_cache.h), so it lives and goes with the cached rig. It
// holds at most kMaxIdle idle solvers (for any mix of feature scales: one per model
// scaling); a solver returned to a full pool replaces the least recently returned one.
// Concurrent requests on one rig each get their own solver (built when none is idle).
//
// Memory (issue 17, "charge what is held"): a pool of a cached rig is attached to a Budget
// (the rig cache's byte bound). Each solver it keeps idle is charged to the budget with its
// measured size (Entry::bytes: its vectors' capacities), and refunded when it is taken out
// or dropped; a solver in use is charged to nothing (as the request's own memory), and one
// the budget has no room for is dropped on return. A pool detached from its budget (the
// rig left the cache) keeps no solver again: requests still holding the rig go on working,
// building solvers as they need them. A pool made on its own (SmileSolverPool()) has no
// budget and keeps up to kMaxIdle.
//
// Thread-safety: Acquire(), idle() and held_bytes() may be called from any thread,
// concurrently; a Lease (and the Entry it holds) is used by one thread at a time. The
// pool's state is guarded by its lock, which a budget shares with all its pools (the
// constructor's `lock`) so that it can drop idle solvers of any of them while it decides
// on a charge; the ...Locked members are for the budget and need that lock held.
#ifndef SMILED_SERVER_RIGS_SOLVER_POOL_H_
#define SMILED_SERVER_RIGS_SOLVER_POOL_H_

#include <cstddef>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "smiled/rig.h"
#include "smiled/smile_defaults.h"
#include "smiled/status.h"

namespace smiled::server {

class SmileSolverPool : public std::enable_shared_from_this<SmileSolverPool> {
 public:
  // Idle solvers kept per rig (each about 0.1 MB for facecap: SmileSolver::HeapBytes() is
  // 99,144 bytes for its 52 shapes and 4 stages).
  static constexpr std::size_t kMaxIdle = 8;

  // A default smile solver for one feature scale, with each stage's shape names shared by
  // the answers that name them.
  struct Entry {
    Eigen::Vector3d scale;
    SmileSolver solver;
    std::vector<std::shared_ptr<const std::vector<std::string>>> stage_shapes;
    std::size_t bytes = 0;  // the memory it takes (MeasureBytes), set when it is built
  };
  // Solvers let go while the lock is held, destroyed by the caller after releasing it.
  using Dropped = std::vector<std::unique_ptr<Entry>>;

  // What an attached pool's idle solvers are charged to (the rig cache). Called with the
  // pool's lock held, which is the budget's own lock.
  class Budget {
   public:
    // Room for `bytes` more to be held idle; the budget may make it by dropping idle
    // solvers of its pools (DropOldestIdleLocked, this pool's too) into `dropped`. False:
    // no room, nothing charged.
    virtual bool ChargeLocked(std::size_t bytes, Dropped* dropped) = 0;
    // `bytes` charged before are held no longer.
    virtual void RefundLocked(std::size_t bytes) = 0;
    virtual ~Budget() = default;
  };

  // Exclusive use of one Entry; returns it to its pool when destroyed.
  class Lease {
   public:
    Lease(Lease&&) noexcept = default;
    Lease& operator=(Lease&&) noexcept = default;
    Lease(const Lease&) = delete;
    Lease& operator=(const Lease&) = delete;
    ~Lease();
    Entry& operator*() const { return *entry_; }
    Entry* operator->() const { return entry_.get(); }

   private:
    friend class SmileSolverPool;
    Lease(std::shared_ptr<SmileSolverPool> pool, std::unique_ptr<Entry> entry)
        : pool_(std::move(pool)), entry_(std::move(entry)) {}
    std::shared_ptr<SmileSolverPool> pool_;
    std::unique_ptr<Entry> entry_;
  };

  // A pool on its own lock and no budget: keeps up to kMaxIdle idle solvers.
  SmileSolverPool();
  // A pool on `lock` (a budget's), keeping solvers only while attached to that budget.
  explicit SmileSolverPool(std::shared_ptr<std::mutex> lock);

  // What `entry` takes in memory: the Entry, its solver's heap (SmileSolver::HeapBytes)
  // and its shared shape lists.
  static std::size_t MeasureBytes(const Entry& entry);

  // An idle solver of `rig` for `scale` (exactly equal), else a new one built by
  // SmileSolver::Create (and its errors). `rig` must be the rig this pool belongs to. The
  // pool must be owned by a shared_ptr.
  Result<Lease> Acquire(const Rig& rig, const Eigen::Vector3d& scale);

  // Idle solvers now, and the bytes they take (for tests and the budget's checks).
  std::size_t idle() const;
  std::size_t held_bytes() const;

  // The lock this pool's state is guarded by.
  const std::shared_ptr<std::mutex>& lock() const { return mu_; }

  // With lock() held, by its budget. Attach: charge every solver kept from now on to
  // `budget` (a pool holding none, attached at most once). Detach: refunds and drops
  // (into `dropped`) every idle solver; none is kept again. DropOldestIdle: refunds and
  // drops the least recently returned idle solver; false when there is none.
  void AttachLocked(Budget* budget);
  void DetachLocked(Dropped* dropped);
  bool DropOldestIdleLocked(Dropped* dropped);

 private:
  void Release(std::unique_ptr<Entry> entry);

  const std::shared_ptr<std::mutex> mu_;
  const bool budgeted_;       // made on a budget's lock: keeps solvers only while attached
  Budget* budget_ = nullptr;  // GUARDED_BY(*mu_); set while attached
  bool detached_ = false;     // GUARDED_BY(*mu_)
  std::vector<std::unique_ptr<Entry>> idle_;  // GUARDED_BY(*mu_), least recently returned first
  std::size_t held_ = 0;                      // GUARDED_BY(*mu_), Σ idle_[i]->bytes
};

}  // namespace smiled::server

#endif  // SMILED_SERVER_RIGS_SOLVER_POOL_H_
