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
// Thread-safety: Acquire() may be called from any thread, concurrently; a Lease (and the
// Entry it holds) is used by one thread at a time.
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
  // Idle solvers kept per rig (MaxBytes bounds their memory: about 120 KB each for
  // facecap's 52 shapes and four stages).
  static constexpr std::size_t kMaxIdle = 8;

  // A default smile solver for one feature scale, with each stage's shape names shared by
  // the answers that name them.
  struct Entry {
    Eigen::Vector3d scale;
    SmileSolver solver;
    std::vector<std::shared_ptr<const std::vector<std::string>>> stage_shapes;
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

  // An estimate of the most memory kMaxIdle idle solvers of `rig` take (every stage moving
  // every shape), for the rig cache's byte bound.
  static std::size_t MaxBytes(const Rig& rig);

  // An idle solver of `rig` for `scale` (exactly equal), else a new one built by
  // SmileSolver::Create (and its errors). `rig` must be the rig this pool belongs to. The
  // pool must be owned by a shared_ptr.
  Result<Lease> Acquire(const Rig& rig, const Eigen::Vector3d& scale);

  // Idle solvers now (for tests).
  std::size_t idle() const;

 private:
  void Release(std::unique_ptr<Entry> entry);

  mutable std::mutex mu_;
  std::vector<std::unique_ptr<Entry>> idle_;  // GUARDED_BY(mu_), least recently returned first
};

}  // namespace smiled::server

#endif  // SMILED_SERVER_RIGS_SOLVER_POOL_H_
