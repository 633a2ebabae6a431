// A replica's rig cache (server/rigs/rig_cache.h, DESIGN §14): rigs fetched from the
// primary through a RigFetcher (here a counting fake), checked against their id, bounded by
// the LRU, one fetch for concurrent misses, dropped by Clear(); the byte bound charged for
// the idle solvers held (issue 17).
#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "rig_fixture.h"
#include "server/metrics/metrics.h"
#include "server/rigs/rig_cache.h"
#include "smiled/rig_io.h"
#include "smiled/smile_defaults.h"

using namespace smiled;
using namespace smiled::server;
using nlohmann::json;

namespace {

// A stored rig record as the primary keeps it: compact JSON under its content id. `k`
// varies the geometry (so every k is another content, another id).
storage::Rig Record(int k) {
  auto v = [](double x, double y, double z) { return json::array({x, y, z}); };
  const double s = 0.5 + 0.01 * k;
  const json rig = {
      {"name", "fetched-" + std::to_string(k)},
      {"control_points", test::SymmetricFacePoints()},
      {"blendshapes",
       json::array(
           {{{"name", "mouthSmileLeft"}, {"deltas", {{"mouth_corner_left", v(s, 0.9, 0)}}}},
            {{"name", "mouthSmileRight"}, {"deltas", {{"mouth_corner_right", v(-s, 0.9, 0)}}}},
            {{"name", "jawOpen"}, {"deltas", {{"lower_lip", v(0, -1.6, -0.4)}}}}})}};
  auto parsed = ParseCompactRig(rig.dump());
  REQUIRE(parsed);
  storage::Rig out;
  out.name = parsed->name;
  out.format = "json";
  out.data = WriteCompactRig(*parsed);
  out.created_at = "2026-12-19T00:00:00Z";
  auto id = RigCache::RigId(out.format, out.data);
  REQUIRE(id);
  out.id = *id;
  return out;
}

// A fake primary: the records it holds, the fetches it answered.
struct FakePrimary {
  std::vector<storage::Rig> rigs;
  std::atomic<int> fetches{0};
  std::function<void()> before_answer;  // e.g. waits until every caller has asked
  RigCache::RigFetcher Fetcher() {
    return [this](const std::string& id) -> Result<storage::Rig> {
      ++fetches;
      if (before_answer) before_answer();
      for (const storage::Rig& r : rigs) {
        if (r.id == id) return r;
      }
      return Unexpected(Status::NotFound("no rig " + id));
    };
  }
};

}  // namespace

TEST_CASE("rig fetch: a fetched rig is served and kept; an unknown one is not found",
          "[rig_fetch]") {
  FakePrimary primary;
  primary.rigs = {Record(1)};
  RigCache cache(primary.Fetcher(), std::make_shared<Metrics>());
  CHECK(cache.remote());
  auto rig = cache.Get(primary.rigs[0].id);
  REQUIRE(rig);
  CHECK((*rig)->id == primary.rigs[0].id);
  CHECK((*rig)->name == "fetched-1");
  CHECK(WriteCompactRig(*(*rig)->rig) == primary.rigs[0].data);
  REQUIRE(cache.Get(primary.rigs[0].id));
  CHECK(primary.fetches == 1);  // the second came from the cache
  auto missing = cache.Get(Record(2).id);
  REQUIRE_FALSE(missing);
  CHECK(missing.error().code() == StatusCode::kNotFound);
  CHECK(primary.fetches == 2);
  // An id no rig can have is not found without asking the primary (found by probing: made-up
  // ids held a replica's workers on the primary, up to the fetch timeout each).
  for (const std::string& bad :
       {std::string("rig_dead"), std::string("rig_") + std::string(60, 'g'),
        std::string("rig_") + std::string(59, 'a'), std::string("RIG_") + std::string(60, 'a'),
        std::string("rig_") + std::string(60, 'A'), std::string("")}) {
    INFO(bad);
    auto r = cache.Get(bad);
    REQUIRE_FALSE(r);
    CHECK(r.error().code() == StatusCode::kNotFound);
  }
  CHECK(primary.fetches == 2);
  // Registering, listing and deleting belong to the primary.
  CHECK(cache.Delete(primary.rigs[0].id).code() == StatusCode::kFailedPrecondition);
  CHECK(cache.List().error().code() == StatusCode::kFailedPrecondition);
}

TEST_CASE("rig fetch: content that does not hash to the id is refused", "[rig_fetch]") {
  FakePrimary primary;
  storage::Rig forged = Record(3);
  forged.data = Record(4).data;  // another rig's content under rig 3's id
  storage::Rig renamed = Record(5);
  renamed.id = Record(6).id;  // an answer for another id
  primary.rigs = {forged, renamed};
  auto metrics = std::make_shared<Metrics>();
  RigCache cache(primary.Fetcher(), metrics);
  for (const storage::Rig& bad : primary.rigs) {
    auto got = cache.Get(bad.id);
    REQUIRE_FALSE(got);
    CHECK(got.error().code() == StatusCode::kDataLoss);
    CHECK_THAT(got.error().message(), Catch::Contains("refused"));
  }
  CHECK(cache.size() == 0);
  // Refused answers are not kept: a second ask fetches again.
  CHECK_FALSE(cache.Get(forged.id));
  CHECK(primary.fetches == 3);
  CHECK_THAT(metrics->Render(), Catch::Contains("smiled_replica_rig_fetches_refused_total 3"));

  // The check itself, for both id schemes.
  CHECK(RigCache::CheckContentId(Record(7)).ok());
  storage::Rig legacy = Record(8);
  legacy.id = RigCache::LegacyRigId(legacy.format, legacy.data);
  CHECK(RigCache::CheckContentId(legacy).ok());
  legacy.format = "glb";  // the format is part of what the id names
  CHECK(RigCache::CheckContentId(legacy).code() == StatusCode::kDataLoss);
}

namespace {

constexpr int kCallers = 8;

// Holds the fetch until every caller has asked (then a little longer, so that the last
// ones are waiting on the flight), at most 5 s.
std::function<void()> WaitForCallers(std::atomic<int>& asked) {
  return [&asked] {
    const auto limit = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (asked.load() < kCallers && std::chrono::steady_clock::now() < limit) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  };
}

}  // namespace

TEST_CASE("rig fetch: concurrent misses of one id make one fetch", "[rig_fetch]") {
  FakePrimary primary;
  primary.rigs = {Record(9)};
  std::atomic<int> asked{0};
  primary.before_answer = WaitForCallers(asked);
  RigCache cache(primary.Fetcher(), std::make_shared<Metrics>());
  std::vector<std::shared_ptr<const RegisteredRig>> got(kCallers);
  std::vector<std::thread> threads;
  for (int i = 0; i < kCallers; ++i) {
    threads.emplace_back([&, i] {
      ++asked;
      auto r = cache.Get(primary.rigs[0].id);
      if (r) got[i] = *r;
    });
  }
  for (auto& t : threads) t.join();
  CHECK(primary.fetches == 1);
  for (int i = 0; i < kCallers; ++i) {
    REQUIRE(got[i]);
    CHECK(got[i] == got[0]);  // one parsed rig shared by all
  }
  // A miss that fails is shared too, and not kept.
  FakePrimary empty;
  std::atomic<int> asked_empty{0};
  empty.before_answer = WaitForCallers(asked_empty);
  RigCache none(empty.Fetcher(), std::make_shared<Metrics>());
  std::atomic<int> not_found{0};
  threads.clear();
  for (int i = 0; i < kCallers; ++i) {
    threads.emplace_back([&] {
      ++asked_empty;
      auto r = none.Get(primary.rigs[0].id);
      if (!r && r.error().code() == StatusCode::kNotFound) ++not_found;
    });
  }
  for (auto& t : threads) t.join();
  CHECK(empty.fetches == 1);
  CHECK(not_found == kCallers);
}

TEST_CASE("rig fetch: the LRU bound holds; evicted rigs are fetched again", "[rig_fetch]") {
  FakePrimary primary;
  for (int k = 10; k < 16; ++k) primary.rigs.push_back(Record(k));
  // The estimate of one rig, to size a cache of two.
  RigCache probe(primary.Fetcher(), std::make_shared<Metrics>());
  REQUIRE(probe.Get(primary.rigs[0].id));
  const std::size_t one = probe.bytes();
  REQUIRE(one > 0);
  primary.fetches = 0;

  RigCacheOptions options;
  options.max_bytes = 2 * one + one / 2;
  RigCache cache(primary.Fetcher(), std::make_shared<Metrics>(), options);
  for (const storage::Rig& r : primary.rigs) {
    REQUIRE(cache.Get(r.id));
    CHECK(cache.bytes() <= options.max_bytes);
    CHECK(cache.size() <= 2);
  }
  CHECK(cache.size() == 2);
  CHECK(primary.fetches == 6);
  // The two most recent are held; the first was evicted and is fetched again.
  REQUIRE(cache.Get(primary.rigs[5].id));
  REQUIRE(cache.Get(primary.rigs[4].id));
  CHECK(primary.fetches == 6);
  REQUIRE(cache.Get(primary.rigs[0].id));
  CHECK(primary.fetches == 7);
  CHECK(cache.bytes() <= options.max_bytes);
}

TEST_CASE("rig fetch: Clear() drops every rig, and a deleted one is not found again",
          "[rig_fetch]") {
  FakePrimary primary;
  primary.rigs = {Record(20), Record(21)};
  RigCache cache(primary.Fetcher(), std::make_shared<Metrics>());
  const std::string deleted = primary.rigs[0].id;
  REQUIRE(cache.Get(deleted));
  REQUIRE(cache.Get(primary.rigs[1].id));
  CHECK(cache.size() == 2);
  primary.rigs.erase(primary.rigs.begin());  // deleted on the primary
  REQUIRE(cache.Get(deleted));               // still cached until the replica learns of it
  cache.Clear();
  CHECK(cache.size() == 0);
  CHECK(cache.bytes() == 0);
  auto gone = cache.Get(deleted);
  REQUIRE_FALSE(gone);
  CHECK(gone.error().code() == StatusCode::kNotFound);
  CHECK(cache.Get(primary.rigs[0].id));
}

// Issue 17, "charge what is held": the byte bound counts each cached rig's RigBytes and the
// idle solvers its pool keeps (measured), not the most the pool could keep.
namespace {

// One request's solve on `rig` at `scale` through its pool: the lease is returned on exit.
// Returns the size of the solver used.
std::size_t SolveOnce(const RegisteredRig& rig, const Eigen::Vector3d& scale) {
  auto lease = rig.solvers->Acquire(*rig.rig, scale);
  REQUIRE(lease);
  SolverSummary s = (*lease)->solver.MakeSummary();
  (*lease)->solver.Solve(FeatureVector(6.0, 0.4, 0.02), &s);
  return (*lease)->bytes;
}

Eigen::Vector3d Scale(int k) { return kDefaultFeatureScale * (1.0 + 0.25 * k); }

// The bytes one idle solver of Record(k)'s rig is charged (a cache holding only it).
std::size_t SolverBytes(FakePrimary& primary, const std::string& id) {
  RigCache cache(primary.Fetcher(), std::make_shared<Metrics>());
  auto rig = cache.Get(id);
  REQUIRE(rig);
  SolveOnce(**rig, kDefaultFeatureScale);
  REQUIRE(cache.solver_bytes() > 0);
  return cache.solver_bytes();
}

}  // namespace

TEST_CASE("rig cache: a rig is charged its RigBytes until solvers are held (issue 17)",
          "[rig_fetch]") {
  FakePrimary primary;
  primary.rigs = {Record(30), Record(31)};
  RigCache cache(primary.Fetcher(), std::make_shared<Metrics>());
  auto a = cache.Get(primary.rigs[0].id);
  REQUIRE(a);
  const std::size_t rig_a = RigCache::RigBytes(*(*a)->rig);
  CHECK(cache.bytes() == rig_a);  // no solver exists yet: nothing more is charged
  CHECK(cache.solver_bytes() == 0);
  auto b = cache.Get(primary.rigs[1].id);
  REQUIRE(b);
  const std::size_t rigs = rig_a + RigCache::RigBytes(*(*b)->rig);
  CHECK(cache.bytes() == rigs);

  // A solver in use is the request's; returned, it is charged what it measured.
  std::size_t one = 0;
  {
    auto lease = (*a)->solvers->Acquire(*(*a)->rig, kDefaultFeatureScale);
    REQUIRE(lease);
    CHECK(cache.bytes() == rigs);
    one = (*lease)->bytes;
  }
  CHECK(cache.solver_bytes() == one);
  CHECK(cache.bytes() == rigs + one);
  // Sanity of the measure: at least each stage's stacked deltas (18 doubles per variable)
  // and the Entry itself; this three-shape rig's solver is a few KB, not facecap's ~120 KB.
  {
    auto lease = (*a)->solvers->Acquire(*(*a)->rig, kDefaultFeatureScale);
    REQUIRE(lease);
    std::size_t floor = sizeof(SmileSolverPool::Entry);
    for (const SmileSolver::Stage& s : (*lease)->solver.stages()) {
      floor += 18 * sizeof(double) * static_cast<std::size_t>(s.solver.num_variables());
    }
    CHECK(one > floor);
    CHECK(one < 64 * 1024);
    CHECK(cache.bytes() == rigs);  // taken out: refunded
  }

  // After k calls at k feature scales, k solvers are held and charged, one size each.
  for (int k = 1; k < 4; ++k) CHECK(SolveOnce(**a, Scale(k)) == one);
  CHECK((*a)->solvers->idle() == 4);
  CHECK((*a)->solvers->held_bytes() == 4 * one);
  CHECK(cache.solver_bytes() == 4 * one);
  CHECK(cache.bytes() == rigs + 4 * one);
  SolveOnce(**b, kDefaultFeatureScale);
  CHECK(cache.bytes() == rigs + 4 * one + (*b)->solvers->held_bytes());
  cache.Clear();
  CHECK(cache.bytes() == 0);  // every charge was refunded
  CHECK(cache.solver_bytes() == 0);
  CHECK((*a)->solvers->idle() == 0);
}

TEST_CASE("rig cache: idle solvers go before rigs; a solver never evicts a rig (issue 17)",
          "[rig_fetch]") {
  FakePrimary primary;
  for (int k = 40; k < 70; ++k) primary.rigs.push_back(Record(k));
  const std::size_t solver = SolverBytes(primary, primary.rigs[0].id);
  RigCache probe(primary.Fetcher(), std::make_shared<Metrics>());
  REQUIRE(probe.Get(primary.rigs[0].id));
  const std::size_t rig = probe.bytes();
  REQUIRE(solver >= rig);  // so one rig and its solver hold room for two rigs
  primary.fetches = 0;

  RigCacheOptions options;
  options.max_bytes = rig + solver;  // one rig and its solver, or `fit` rigs alone
  const std::size_t fit = options.max_bytes / rig;
  REQUIRE(fit < primary.rigs.size());
  RigCache cache(primary.Fetcher(), std::make_shared<Metrics>(), options);
  auto a = cache.Get(primary.rigs[0].id);
  REQUIRE(a);
  SolveOnce(**a, kDefaultFeatureScale);
  CHECK((*a)->solvers->idle() == 1);
  CHECK(cache.bytes() == rig + solver);
  // A second rig: a's idle solver is dropped, no rig is evicted.
  auto b = cache.Get(primary.rigs[1].id);
  REQUIRE(b);
  CHECK(cache.size() == 2);
  CHECK((*a)->solvers->idle() == 0);
  CHECK(cache.bytes() == 2 * rig);
  // b's solver does not fit beside both rigs: dropped on return, both rigs stay.
  SolveOnce(**b, kDefaultFeatureScale);
  CHECK((*b)->solvers->idle() == 0);
  CHECK(cache.size() == 2);
  CHECK(cache.bytes() == 2 * rig);
  // Rigs fill the bound; none is evicted before it is full.
  for (std::size_t k = 2; k < fit; ++k) REQUIRE(cache.Get(primary.rigs[k].id));
  CHECK(cache.size() == fit);
  CHECK(primary.fetches == static_cast<int>(fit));
  REQUIRE(cache.Get(primary.rigs[1].id));  // b is used again: a is the least recent
  CHECK(primary.fetches == static_cast<int>(fit));
  // One more evicts the least recently used (a), which stays valid for its holder; its
  // pool, detached, keeps nothing again and charges nothing.
  REQUIRE(cache.Get(primary.rigs[fit].id));
  CHECK(cache.size() == fit);
  CHECK(cache.bytes() == fit * rig);
  SolveOnce(**a, kDefaultFeatureScale);
  CHECK((*a)->solvers->idle() == 0);
  CHECK(cache.bytes() == fit * rig);
  REQUIRE(cache.Get(primary.rigs[1].id));
  CHECK(primary.fetches == static_cast<int>(fit) + 1);
  REQUIRE(cache.Get(primary.rigs[0].id));  // fetched again
  CHECK(primary.fetches == static_cast<int>(fit) + 2);
}

TEST_CASE("rig cache: the byte bound holds under 4 threads calling many rigs (issue 17)",
          "[rig_fetch]") {
  FakePrimary primary;
  primary.rigs.push_back(Record(10));
  const std::size_t solver = SolverBytes(primary, primary.rigs[0].id);
  RigCache probe(primary.Fetcher(), std::make_shared<Metrics>());
  REQUIRE(probe.Get(primary.rigs[0].id));
  const std::size_t rig = probe.bytes();

  RigCacheOptions options;
  options.max_bytes = 3 * rig + 2 * solver;  // rigs and solvers compete for the room
  const std::size_t fit = options.max_bytes / rig;
  for (int k = 11; primary.rigs.size() < 2 * fit + 2 && k < 100; ++k) {
    primary.rigs.push_back(Record(k));
  }
  REQUIRE(primary.rigs.size() > fit);
  primary.fetches = 0;
  auto cache = std::make_unique<RigCache>(primary.Fetcher(), std::make_shared<Metrics>(), options);
  std::atomic<int> failed{0}, over{0};
  std::atomic<std::size_t> most{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < 150; ++i) {
        // Rigs and scales in a per-thread order; every 7th call holds a solver of one rig
        // while another is fetched (evictions under a lease).
        const std::size_t r = static_cast<std::size_t>(t * 5 + i * (t + 1)) % primary.rigs.size();
        auto got = cache->Get(primary.rigs[r].id);
        if (!got) {
          ++failed;
          continue;
        }
        {
          auto lease = (*got)->solvers->Acquire(*(*got)->rig, Scale((i + t) % 3));
          if (!lease) {
            ++failed;
            continue;
          }
          SolverSummary s = (*lease)->solver.MakeSummary();
          (*lease)->solver.Solve(FeatureVector(6.0, 0.4, 0.02), &s);
          if (i % 7 == 0 && !cache->Get(primary.rigs[(r + 6) % primary.rigs.size()].id)) {
            ++failed;
          }
        }  // the solver goes back
        const std::size_t now = cache->bytes();
        std::size_t seen = most.load();
        while (now > seen && !most.compare_exchange_weak(seen, now)) {
        }
        if (now > options.max_bytes) ++over;  // Catch2 2 is not thread-safe: count, check after
      }
    });
  }
  for (std::thread& t : threads) t.join();
  CHECK(failed == 0);
  CHECK(over == 0);
  CHECK(most.load() <= options.max_bytes);
  CHECK(most.load() > 0);
  CHECK(cache->size() <= fit);
  CHECK(cache->bytes() <= options.max_bytes);
  CHECK(cache->bytes() == cache->size() * rig + cache->solver_bytes());
  CHECK(primary.fetches > static_cast<int>(primary.rigs.size()));  // evicted, fetched again

  // A rig held across the cache's end keeps working; its solver is dropped on return.
  auto held = cache->Get(primary.rigs[0].id);
  REQUIRE(held);
  {
    auto lease = (*held)->solvers->Acquire(*(*held)->rig, kDefaultFeatureScale);
    REQUIRE(lease);
    cache->Clear();
    CHECK(cache->bytes() == 0);  // every charge was refunded
    REQUIRE(cache->Get(primary.rigs[1].id));
    cache.reset();
    SolverSummary s = (*lease)->solver.MakeSummary();
    (*lease)->solver.Solve(FeatureVector(6.0, 0.4, 0.02), &s);
  }
  CHECK((*held)->solvers->idle() == 0);
}
