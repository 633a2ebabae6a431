// ModelRegistry (server/model/model_registry.h): publish, pinned versions, concurrent reads.
#include "server/model/model_registry.h"

#include <atomic>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include <catch2/catch.hpp>

#include "server/metrics/metrics.h"
#include "server/model/train_model.h"

using namespace smiled;
using namespace smiled::server;

namespace {

storage::TrainingSnapshot Snapshot() {
  storage::TrainingSnapshot s;
  for (int i = 0; i < 12; ++i) {
    storage::FaceWithAggregate f;
    f.face.id = "f" + std::to_string(10 + i);
    f.face.features = {-8.0 + 8.0 * (i % 4), 0.34 + 0.06 * (i / 4), 0.08 * (i % 2)};
    f.aggregate.n = 25;
    f.aggregate.mean = 1.0 + 2.0 * (i / 6) + 0.01 * i;
    f.aggregate.m2 = 0.04 * 24;
    s.faces.push_back(f);
  }
  s.fingerprint = "reg";
  return s;
}

std::shared_ptr<const Model> ModelV(std::int64_t v) {
  const ModelVersion m = TrainModel(Snapshot(), {}, {v, "2026-01-01T00:00:00Z", "fp"});
  REQUIRE(m.model);
  return m.model;
}

}  // namespace

TEST_CASE("model_registry: publish swaps the current model; null and repeats are ignored",
          "[registry]") {
  auto metrics = std::make_shared<Metrics>();
  ModelRegistry r({}, nullptr, metrics);
  CHECK(!r.Current());
  CHECK(r.CurrentVersion() == 0);
  CHECK_FALSE(r.Publish(nullptr));
  const auto v1 = ModelV(1);
  CHECK(r.Publish(v1));
  CHECK(r.Current() == v1);
  CHECK_FALSE(r.Publish(ModelV(1)));  // the version already served
  CHECK(r.Current() == v1);
  CHECK(r.last_published_at() == "2026-01-01T00:00:00Z");
  CHECK_THAT(metrics->Render(), Catch::Contains("smiled_model_version 1"));
  // Without a loader only published versions are found.
  CHECK(*r.Version(1) == v1);
  CHECK(r.Version(2).error().code() == StatusCode::kNotFound);
}

TEST_CASE("model_registry: pinned versions are loaded once, kept, and bounded", "[registry]") {
  std::map<std::int64_t, std::string> disk;
  for (std::int64_t v = 1; v <= 6; ++v) disk[v] = ModelV(v)->json();
  disk[7] = R"({"version": 7})";
  std::atomic<int> loads{0};
  ModelRegistry r(
      ModelRegistryOptions{2},
      [&](std::int64_t v) -> Result<std::string> {
        ++loads;
        auto it = disk.find(v);
        if (it == disk.end()) return Unexpected(Status::NotFound("none"));
        return it->second;
      },
      nullptr);
  r.Publish(ModelV(6));
  auto v2 = r.Version(2);
  REQUIRE(v2);
  CHECK((*v2)->version() == 2);
  CHECK((*v2)->json() == disk[2]);
  CHECK(*r.Version(2) == *v2);  // pinned: not loaded again
  CHECK(loads == 1);
  CHECK(*r.Version(6) == r.Current());  // the current one needs no load
  CHECK(loads == 1);
  CHECK(r.Version(99).error().code() == StatusCode::kNotFound);
  CHECK(r.Version(7).error().code() == StatusCode::kDataLoss);
  // Capacity 2 besides the current: loading 1, 3, 4 evicts the lowest, never the current.
  REQUIRE(r.Version(1));
  REQUIRE(r.Version(3));
  REQUIRE(r.Version(4));
  const int before = loads;
  REQUIRE(r.Version(4));
  REQUIRE(r.Version(3));
  CHECK(loads == before);
  REQUIRE(r.Version(1));  // evicted: loaded again
  CHECK(loads == before + 1);
  CHECK(r.CurrentVersion() == 6);
}

TEST_CASE("model_registry: readers see whole models while versions are published", "[registry]") {
  std::vector<std::shared_ptr<const Model>> models;
  for (std::int64_t v = 1; v <= 12; ++v) models.push_back(ModelV(v));
  ModelRegistry r({}, nullptr, nullptr);
  r.Publish(models.front());
  std::atomic<bool> done{false};
  std::atomic<int> bad{0};
  std::atomic<long> reads{0};
  std::vector<std::thread> readers;
  for (int t = 0; t < 4; ++t) {
    readers.emplace_back([&] {
      std::int64_t last = 0;
      while (!done) {
        const auto m = r.Current();
        // Never null after the first publish, never older than a version seen before,
        // and usable while the next version is swapped in.
        if (!m || m->version() < last || m->labels().empty() || m->json().empty()) ++bad;
        if (m) {
          last = m->version();
          if (!m->Sample(0, 1, static_cast<std::uint64_t>(last), {})) ++bad;
        }
        ++reads;
      }
    });
  }
  for (std::size_t i = 1; i < models.size(); ++i) {
    CHECK(r.Publish(models[i]));
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  done = true;
  for (auto& t : readers) t.join();
  CHECK(bad == 0);
  CHECK(reads > 0);
  CHECK(r.CurrentVersion() == 12);
}
