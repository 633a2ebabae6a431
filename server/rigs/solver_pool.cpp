#include "server/rigs/solver_pool.h"

#include <string>
#include <utility>

namespace smiled::server {

SmileSolverPool::Lease::~Lease() {
  if (pool_ && entry_) pool_->Release(std::move(entry_));
}

std::size_t SmileSolverPool::MaxBytes(const Rig& rig) {
  // Per stage and variable: the 18 stacked deltas, three 5-row Jacobian-sized matrices and
  // about a dozen workspace and bound vectors; per shape, its name held four times (the
  // solver's shape, variable and option names, the stage's shape list).
  constexpr std::size_t kDoublesPerVariable = 18 + 3 * 5 + 13;
  std::size_t names = 0;
  for (const Blendshape& b : rig.blendshapes) names += 4 * (b.name.size() + sizeof(std::string));
  const std::size_t stage =
      rig.blendshapes.size() * kDoublesPerVariable * sizeof(double) + names + 1024;
  return kMaxIdle * static_cast<std::size_t>(kNumSmileStages) * stage;
}

Result<SmileSolverPool::Lease> SmileSolverPool::Acquire(const Rig& rig,
                                                        const Eigen::Vector3d& scale) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (auto it = idle_.rbegin(); it != idle_.rend(); ++it) {
      if (((*it)->scale.array() == scale.array()).all()) {
        std::unique_ptr<Entry> entry = std::move(*it);
        idle_.erase(std::next(it).base());
        return Lease(shared_from_this(), std::move(entry));
      }
    }
  }
  Result<SmileSolver> solver = SmileSolver::Create(rig, scale);
  if (!solver) return Unexpected(solver.error());
  std::vector<std::shared_ptr<const std::vector<std::string>>> shapes;
  for (const SmileSolver::Stage& s : solver->stages()) {
    shapes.push_back(std::make_shared<const std::vector<std::string>>(s.shapes));
  }
  auto entry = std::make_unique<Entry>(Entry{scale, std::move(*solver), std::move(shapes)});
  return Lease(shared_from_this(), std::move(entry));
}

void SmileSolverPool::Release(std::unique_ptr<Entry> entry) {
  std::lock_guard<std::mutex> lock(mu_);
  if (idle_.size() >= kMaxIdle) idle_.erase(idle_.begin());
  idle_.push_back(std::move(entry));
}

std::size_t SmileSolverPool::idle() const {
  std::lock_guard<std::mutex> lock(mu_);
  return idle_.size();
}

}  // namespace smiled::server
