#include "server/rigs/solver_pool.h"

#include <cassert>
#include <string>
#include <utility>

#include "smiled/heap_bytes.h"

namespace smiled::server {

SmileSolverPool::Lease::~Lease() {
  if (pool_ && entry_) pool_->Release(std::move(entry_));
}

SmileSolverPool::SmileSolverPool() : mu_(std::make_shared<std::mutex>()), budgeted_(false) {}

SmileSolverPool::SmileSolverPool(std::shared_ptr<std::mutex> lock)
    : mu_(std::move(lock)), budgeted_(true) {}

std::size_t SmileSolverPool::MeasureBytes(const Entry& entry) {
  // A shared shape list: its vector and control block (a vtable pointer and two counts,
  // one allocation by make_shared) and the names it holds.
  constexpr std::size_t kSharedList = sizeof(std::vector<std::string>) + 2 * sizeof(void*);
  std::size_t bytes = sizeof(Entry) + entry.solver.HeapBytes() +
                      entry.stage_shapes.capacity() * sizeof(entry.stage_shapes[0]);
  for (const auto& shapes : entry.stage_shapes) bytes += kSharedList + HeapBytes(*shapes);
  return bytes;
}

Result<SmileSolverPool::Lease> SmileSolverPool::Acquire(const Rig& rig,
                                                        const Eigen::Vector3d& scale) {
  {
    std::lock_guard<std::mutex> lock(*mu_);
    for (auto it = idle_.rbegin(); it != idle_.rend(); ++it) {
      if (((*it)->scale.array() == scale.array()).all()) {
        std::unique_ptr<Entry> entry = std::move(*it);
        idle_.erase(std::next(it).base());
        held_ -= entry->bytes;
        if (budget_ != nullptr) budget_->RefundLocked(entry->bytes);
        return Lease(shared_from_this(), std::move(entry));
      }
    }
  }
  Result<SmileSolver> solver = SmileSolver::Create(rig, scale);
  if (!solver) return Unexpected(solver.error());
  std::vector<std::shared_ptr<const std::vector<std::string>>> shapes;
  shapes.reserve(solver->stages().size());
  for (const SmileSolver::Stage& s : solver->stages()) {
    shapes.push_back(std::make_shared<const std::vector<std::string>>(s.shapes));
  }
  auto entry = std::make_unique<Entry>(Entry{scale, std::move(*solver), std::move(shapes)});
  entry->bytes = MeasureBytes(*entry);
  return Lease(shared_from_this(), std::move(entry));
}

void SmileSolverPool::Release(std::unique_ptr<Entry> entry) {
  Dropped dropped;  // destroyed after the lock is released
  std::lock_guard<std::mutex> lock(*mu_);
  if (budgeted_ && budget_ == nullptr) {  // not (or no longer) in a cache: keep nothing
    dropped.push_back(std::move(entry));
    return;
  }
  if (idle_.size() >= kMaxIdle) DropOldestIdleLocked(&dropped);
  if (budget_ != nullptr && !budget_->ChargeLocked(entry->bytes, &dropped)) {
    dropped.push_back(std::move(entry));
    return;
  }
  held_ += entry->bytes;
  idle_.push_back(std::move(entry));
}

void SmileSolverPool::AttachLocked(Budget* budget) {
  assert(budgeted_ && budget_ == nullptr && !detached_ && idle_.empty());
  if (detached_) return;
  budget_ = budget;
}

void SmileSolverPool::DetachLocked(Dropped* dropped) {
  while (DropOldestIdleLocked(dropped)) {
  }
  budget_ = nullptr;
  detached_ = true;
}

bool SmileSolverPool::DropOldestIdleLocked(Dropped* dropped) {
  if (idle_.empty()) return false;
  std::unique_ptr<Entry> oldest = std::move(idle_.front());
  idle_.erase(idle_.begin());
  held_ -= oldest->bytes;
  if (budget_ != nullptr) budget_->RefundLocked(oldest->bytes);
  dropped->push_back(std::move(oldest));
  return true;
}

std::size_t SmileSolverPool::idle() const {
  std::lock_guard<std::mutex> lock(*mu_);
  return idle_.size();
}

std::size_t SmileSolverPool::held_bytes() const {
  std::lock_guard<std::mutex> lock(*mu_);
  return held_;
}

}  // namespace smiled::server
