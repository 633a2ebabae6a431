// A replica's rig cache (server/rigs/rig_cache.h, DESIGN §14): rigs fetched from the
// primary through a RigFetcher (here a counting fake), checked against their id, bounded by
// the LRU, one fetch for concurrent misses, dropped by Clear().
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
