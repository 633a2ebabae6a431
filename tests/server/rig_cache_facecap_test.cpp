// The rig cache's byte bound with facecap-size rigs (issue 17, "charge what is held"):
// charged for the idle solvers it holds, not the most a pool could hold, a 1 MiB cache keeps
// as many facecap rigs as RigBytes alone allows (what it kept before solvers were pooled),
// and a replica's fetches are those of an LRU of that many rigs. Needs the shared rigs
// ($SMILED_RIGS_DIR/facecap.rig.json); CTest skips this file without them.
#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <list>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <catch2/catch.hpp>

#include "server/metrics/metrics.h"
#include "server/rigs/rig_cache.h"
#include "smiled/rig_io.h"
#include "smiled/smile_defaults.h"

using namespace smiled;
using namespace smiled::server;

namespace {

std::string FacecapText() {
  const char* dir = std::getenv("SMILED_RIGS_DIR");
  std::ifstream in(std::string(dir != nullptr ? dir : "../shared/rigs") + "/facecap.rig.json",
                   std::ios::binary);
  REQUIRE(in);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// `n` stored records of facecap under names of one length: n contents, one size.
std::vector<storage::Rig> FacecapRecords(int n) {
  auto parsed = ParseCompactRig(FacecapText());
  REQUIRE(parsed);
  std::vector<storage::Rig> out;
  for (int k = 0; k < n; ++k) {
    Rig rig = *parsed;
    rig.name = "facecap-" + std::to_string(100 + k);
    storage::Rig r;
    r.name = rig.name;
    r.format = "json";
    r.data = WriteCompactRig(rig);
    r.created_at = "2026-12-20T00:00:00Z";
    auto id = RigCache::RigId(r.format, r.data);
    REQUIRE(id);
    r.id = *id;
    out.push_back(std::move(r));
  }
  return out;
}

// A primary answering `rigs`, counting its answers.
RigCache::RigFetcher Fetcher(const std::vector<storage::Rig>& rigs, std::atomic<int>* fetches) {
  return [&rigs, fetches](const std::string& id) -> Result<storage::Rig> {
    ++*fetches;
    for (const storage::Rig& r : rigs) {
      if (r.id == id) return r;
    }
    return Unexpected(Status::NotFound("no rig " + id));
  };
}

// One rig call: the default smile solve of one target on the rig's pool. Returns the size
// of the solver it used.
std::size_t Call(RigCache& cache, const std::string& id) {
  auto rig = cache.Get(id);
  REQUIRE(rig);
  auto lease = (*rig)->solvers->Acquire(*(*rig)->rig, kDefaultFeatureScale);
  REQUIRE(lease);
  SolverSummary s = (*lease)->solver.MakeSummary();
  (*lease)->solver.Solve(FeatureVector(8.0, 0.4, 0.03), &s);
  return (*lease)->bytes;
}

constexpr std::size_t kOneMiB = std::size_t{1} << 20;

}  // namespace

TEST_CASE("rig cache facecap: a 1 MiB cache keeps as many rigs as before the pool (issue 17)",
          "[rig_cache_facecap]") {
  const std::size_t rig = RigCache::RigBytes(*ParseCompactRig(FacecapRecords(1)[0].data));
  const std::size_t before = kOneMiB / rig;  // each rig was charged RigBytes before the pool
  INFO("facecap RigBytes " << rig << ", rigs in 1 MiB by RigBytes alone " << before);
  REQUIRE(before >= 4);
  const std::vector<storage::Rig> records = FacecapRecords(static_cast<int>(before) + 1);
  std::atomic<int> fetches{0};
  RigCacheOptions options;
  options.max_bytes = kOneMiB;
  RigCache cache(Fetcher(records, &fetches), std::make_shared<Metrics>(), options);

  // Three rigs called: each keeps its solver (the room is there).
  std::size_t solver = 0;
  for (std::size_t k = 0; k < 3; ++k) solver = Call(cache, records[k].id);
  INFO("facecap solver " << solver << " bytes");
  CHECK(solver > 50 * 1024);  // facecap's four stages over 52 shapes
  CHECK(cache.solver_bytes() == 3 * solver);
  CHECK(cache.bytes() == 3 * rig + 3 * solver);

  // `before` rigs called round and round: all stay cached (fetched once each; idle solvers
  // make room for them), the bound holds after every call.
  for (int round = 0; round < 2; ++round) {
    for (std::size_t k = 0; k < before; ++k) {
      Call(cache, records[k].id);
      CHECK(cache.bytes() <= kOneMiB);
    }
  }
  CHECK(cache.size() == before);
  CHECK(fetches == static_cast<int>(before));
  CHECK(cache.bytes() == before * rig + cache.solver_bytes());
  CHECK(cache.solver_bytes() <= kOneMiB - before * rig);
  // One more is one too many: the least recently used rig goes.
  Call(cache, records[before].id);
  CHECK(cache.size() == before);
  CHECK(fetches == static_cast<int>(before) + 1);
  Call(cache, records[0].id);
  CHECK(fetches == static_cast<int>(before) + 2);
}

TEST_CASE("rig cache facecap: a replica serving 31 rigs fetches as an LRU of rigs (issue 17)",
          "[rig_cache_facecap]") {
  const std::vector<storage::Rig> records = FacecapRecords(31);
  // 1 MiB (all 31 fit by RigBytes), and 256 KiB (fewer than 31 do).
  for (const std::size_t bound : {kOneMiB, kOneMiB / 4}) {
    std::atomic<int> fetches{0};
    RigCacheOptions options;
    options.max_bytes = bound;
    RigCache cache(Fetcher(records, &fetches), std::make_shared<Metrics>(), options);
    auto first = cache.Get(records[0].id);
    REQUIRE(first);
    REQUIRE(cache.bytes() == RigCache::RigBytes(*(*first)->rig));  // no solver charged yet
    const std::size_t capacity = bound / cache.bytes();
    cache.Clear();
    fetches = 0;

    // 124 calls, skewed toward a few popular rigs (seeded), and the misses of an LRU that
    // holds `capacity` rigs (the oracle: solvers never take a rig's room).
    std::mt19937 random(17);
    std::list<std::size_t> lru;
    int misses = 0;
    for (int call = 0; call < 124; ++call) {
      const double u = std::uniform_real_distribution<double>(0.0, 1.0)(random);
      const auto k = static_cast<std::size_t>(u * u * static_cast<double>(records.size()));
      Call(cache, records[k].id);
      REQUIRE(cache.bytes() <= bound);
      auto at = std::find(lru.begin(), lru.end(), k);
      if (at != lru.end()) {
        lru.erase(at);
      } else {
        ++misses;
        if (lru.size() == capacity) lru.pop_back();
      }
      lru.push_front(k);
    }
    INFO("bound " << bound << ": capacity " << capacity << " rigs; fetches " << fetches
                  << " for 124 calls");
    CHECK(fetches == misses);
    CHECK(cache.size() == lru.size());
  }
}
