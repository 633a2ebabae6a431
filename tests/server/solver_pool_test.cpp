// The default smile solvers a registered rig keeps (server/rigs/solver_pool.h; issue 17, "A
// cheaper runtime call"): a solver taken from the pool gives bit for bit the answers of one
// built afresh (SmileSolver::Create, what every request did before), whatever it solved
// before; one per feature scale; at most kMaxIdle idle; concurrent leases never share one.
#include <algorithm>
#include <atomic>
#include <cstring>
#include <memory>
#include <thread>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "rig_fixture.h"
#include "server/rigs/solver_pool.h"
#include "smiled/rig_io.h"
#include "smiled/smile_defaults.h"

using namespace smiled;
using namespace smiled::server;
using nlohmann::json;

namespace {

// The shared face with the smile shapes, stretch and a frown (an antagonist: a second stage,
// so targets the smile set cannot reach are screened and solved again).
Rig TwoStageRig() {
  json rig = test::ThreeShapeSmileRig("pool");
  rig["blendshapes"].push_back({{"name", "mouthStretchLeft"},
                                {"deltas", {{"mouth_corner_left", test::Vec3(0.5, -0.4, 0)}}}});
  rig["blendshapes"].push_back(
      {{"name", "mouthFrownLeft"}, {"deltas", {{"mouth_corner_left", test::Vec3(0.1, -0.9, 0)}}}});
  auto parsed = ParseCompactRig(rig.dump());
  REQUIRE(parsed);
  return *parsed;
}

// Targets inside and outside the smile set's reach (negative angles need the frown).
std::vector<FeatureVector> Targets() {
  std::vector<FeatureVector> out;
  for (double angle : {-14.0, -3.0, 0.0, 6.0, 12.0, 30.0}) {
    for (double ext : {0.36, 0.42}) out.emplace_back(angle, ext, 0.02);
  }
  return out;
}

// Every field an answer is made of, compared bit for bit.
void RequireSame(const SolverSummary& a, std::size_t stage_a, const SolverSummary& b,
                 std::size_t stage_b) {
  REQUIRE(stage_a == stage_b);
  REQUIRE(a.weights.size() == b.weights.size());
  const auto bits = [](const auto& x, const auto& y) {
    return std::memcmp(x.data(), y.data(), sizeof(double) * static_cast<std::size_t>(x.size())) ==
           0;
  };
  CHECK(bits(a.weights, b.weights));
  CHECK(bits(a.achieved, b.achieved));
  CHECK(bits(a.achieved_right, b.achieved_right));
  CHECK(std::memcmp(&a.residual, &b.residual, sizeof(double)) == 0);
  CHECK(a.reachable == b.reachable);
  CHECK(a.iterations == b.iterations);
  CHECK(a.termination == b.termination);
}

// The answers of a solver built for this call alone.
struct Fresh {
  std::vector<SolverSummary> summaries;
  std::vector<std::size_t> stages;
};
Fresh SolveFresh(const Rig& rig, const Eigen::Vector3d& scale) {
  auto solver = SmileSolver::Create(rig, scale);
  REQUIRE(solver);
  Fresh out;
  for (const FeatureVector& t : Targets()) {
    SolverSummary s = solver->MakeSummary();
    out.stages.push_back(solver->Solve(t, &s));
    out.summaries.push_back(s);
  }
  return out;
}

void RequireSameAsFresh(SmileSolverPool::Entry& e, const Fresh& fresh) {
  const std::vector<FeatureVector> targets = Targets();
  SolverSummary s = e.solver.MakeSummary();
  for (std::size_t i = 0; i < targets.size(); ++i) {
    const std::size_t stage = e.solver.Solve(targets[i], &s);
    RequireSame(s, stage, fresh.summaries[i], fresh.stages[i]);
  }
}

}  // namespace

TEST_CASE("solver_pool: a reused solver answers bit for bit as a fresh one", "[solver_pool]") {
  const Rig rig = TwoStageRig();
  const Eigen::Vector3d scale = kDefaultFeatureScale;
  const Fresh fresh = SolveFresh(rig, scale);
  std::size_t stage_counts[2] = {0, 0};
  for (std::size_t s : fresh.stages) ++stage_counts[std::min<std::size_t>(s, 1)];
  REQUIRE(stage_counts[0] > 0);  // the targets exercise both stages
  REQUIRE(stage_counts[1] > 0);

  auto pool = std::make_shared<SmileSolverPool>();
  const SmileSolverPool::Entry* first = nullptr;
  {
    auto lease = pool->Acquire(rig, scale);
    REQUIRE(lease);
    first = &**lease;
    RequireSameAsFresh(**lease, fresh);
    REQUIRE((*lease)->stage_shapes.size() == (*lease)->solver.stages().size());
    CHECK(*(*lease)->stage_shapes[0] == (*lease)->solver.stages()[0].shapes);
  }
  CHECK(pool->idle() == 1);
  for (int round = 0; round < 3; ++round) {
    auto lease = pool->Acquire(rig, scale);
    REQUIRE(lease);
    CHECK(&**lease == first);  // the same solver, reused
    CHECK(pool->idle() == 0);
    // Targets in reverse order between rounds: whatever the solver did last does not count.
    const std::vector<FeatureVector> targets = Targets();
    SolverSummary s = (*lease)->solver.MakeSummary();
    for (auto t = targets.rbegin(); t != targets.rend(); ++t) (*lease)->solver.Solve(*t, &s);
    RequireSameAsFresh(**lease, fresh);
  }
}

TEST_CASE("solver_pool: one solver per feature scale", "[solver_pool]") {
  const Rig rig = TwoStageRig();
  const Eigen::Vector3d other{20.0, 0.2, 0.3};
  auto pool = std::make_shared<SmileSolverPool>();
  { REQUIRE(pool->Acquire(rig, kDefaultFeatureScale)); }
  auto lease = pool->Acquire(rig, other);
  REQUIRE(lease);
  CHECK(((*lease)->scale.array() == other.array()).all());
  CHECK(pool->idle() == 1);  // the default-scale one stays idle
  RequireSameAsFresh(**lease, SolveFresh(rig, other));
}

TEST_CASE("solver_pool: at most kMaxIdle idle solvers", "[solver_pool]") {
  const Rig rig = TwoStageRig();
  auto pool = std::make_shared<SmileSolverPool>();
  {
    std::vector<SmileSolverPool::Lease> held;
    for (std::size_t i = 0; i < SmileSolverPool::kMaxIdle + 3; ++i) {
      auto lease = pool->Acquire(rig, kDefaultFeatureScale);
      REQUIRE(lease);
      for (const auto& h : held) CHECK(&*h != &**lease);  // never one solver twice
      held.push_back(std::move(*lease));
    }
    CHECK(pool->idle() == 0);
  }
  CHECK(pool->idle() == SmileSolverPool::kMaxIdle);
}

TEST_CASE("solver_pool: concurrent leases agree with a fresh solver", "[solver_pool]") {
  const Rig rig = TwoStageRig();
  const Fresh fresh = SolveFresh(rig, kDefaultFeatureScale);
  auto pool = std::make_shared<SmileSolverPool>();
  std::atomic<int> failed{0}, differed{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&] {
      for (int i = 0; i < 5; ++i) {
        auto lease = pool->Acquire(rig, kDefaultFeatureScale);
        if (!lease) {
          ++failed;
          continue;
        }
        const std::vector<FeatureVector> targets = Targets();
        SolverSummary s = (*lease)->solver.MakeSummary();
        for (std::size_t k = 0; k < targets.size(); ++k) {
          const std::size_t stage = (*lease)->solver.Solve(targets[k], &s);
          // Catch2 2 assertions are not thread-safe: compare here, report after the join.
          const bool same =
              stage == fresh.stages[k] && s.weights.size() == fresh.summaries[k].weights.size() &&
              std::memcmp(s.weights.data(), fresh.summaries[k].weights.data(),
                          sizeof(double) * static_cast<std::size_t>(s.weights.size())) == 0;
          if (!same) ++differed;
        }
      }
    });
  }
  for (std::thread& t : threads) t.join();
  CHECK(failed == 0);
  CHECK(differed == 0);
  CHECK(pool->idle() >= 1);
  CHECK(pool->idle() <= 4);
}
