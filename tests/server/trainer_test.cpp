// Trainer (server/trainer/trainer.h) on a real store with a fake clock: what each outcome
// leaves serving and reports (status, degraded, metrics).
#include "server/trainer/trainer.h"

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>

#include <httplib.h>
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "server/api/api.h"
#include "server/metrics/metrics.h"
#include "server/simulate/simulate.h"

namespace fs = std::filesystem;
using namespace smiled;
using namespace smiled::server;

namespace {

// A fake wall clock: each reading is `step` after the previous one.
struct FakeClock {
  std::chrono::system_clock::time_point now =
      std::chrono::sys_days{std::chrono::year{2026} / 12 / 18} + std::chrono::hours(9);
  std::chrono::milliseconds step{250};
  WallClock clock() {
    return [this] {
      const auto t = now;
      now += step;
      return t;
    };
  }
};

struct Fixture {
  explicit Fixture(bool seed) {
    std::string tmpl = (fs::temp_directory_path() / "smiled-trainer-XXXXXX").string();
    REQUIRE(mkdtemp(tmpl.data()) != nullptr);
    dir = tmpl;
    storage::StoreOptions o;
    o.path = dir + "/smiled.db";
    o.synchronous = storage::Synchronous::kNormal;
    auto opened = storage::Store::Open(o);
    REQUIRE(opened);
    store = std::move(*opened);
    if (seed) {
      auto survey = simulate::Simulate();
      REQUIRE(survey);
      REQUIRE(simulate::SeedIfEmpty(*store, *survey));
    }
    models = std::make_unique<ModelRegistry>(ModelRegistryOptions{}, StoreVersionLoader(*store),
                                             metrics);
    TrainerOptions options;
    options.debounce.quiet = std::chrono::hours(1);  // no background training in these tests
    options.debounce.max_staleness = std::chrono::hours(2);
    trainer = std::make_unique<Trainer>(*store, *models, options, metrics, clock.clock());
  }
  ~Fixture() {
    trainer->Stop();
    store->Close();
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
  std::string dir;
  FakeClock clock;
  std::shared_ptr<Metrics> metrics = std::make_shared<Metrics>();
  std::unique_ptr<storage::Store> store;
  std::unique_ptr<ModelRegistry> models;
  std::unique_ptr<Trainer> trainer;
};

}  // namespace

TEST_CASE("trainer: no data is reported, degraded, and publishes nothing", "[trainer]") {
  Fixture f(/*seed=*/false);
  const TrainingAttempt a = f.trainer->RetrainNow("startup");
  CHECK(a.outcome == TrainOutcome::kNoData);
  CHECK(a.reason == "no faces are stored yet");
  CHECK(a.version == 0);
  CHECK(!f.models->Current());
  REQUIRE(f.trainer->degraded());
  CHECK_THAT(*f.trainer->degraded(), Catch::Contains("no_data"));
  const std::string m = f.metrics->Render();
  CHECK_THAT(m, Catch::Contains(R"(smiled_retrains_total{outcome="no_data"} 1)"));
  CHECK_THAT(m, Catch::Contains("smiled_model_degraded 1"));
}

TEST_CASE("trainer: publishes with the injected clock, then is unchanged", "[trainer]") {
  Fixture f(/*seed=*/true);
  const TrainingAttempt a = f.trainer->RetrainNow("manual");
  REQUIRE(a.outcome == TrainOutcome::kPublished);
  CHECK(a.version == 1);
  CHECK(a.started_at == "2026-12-18T09:00:00.000Z");
  CHECK(a.finished_at == "2026-12-18T09:00:00.500Z");
  CHECK(a.duration_seconds == 0.5);  // three readings 250 ms apart: start, created, end
  REQUIRE(f.models->Current());
  CHECK(f.models->Current()->created_at() == "2026-12-18T09:00:00.250Z");
  CHECK_FALSE(f.trainer->degraded());
  CHECK(f.trainer->status().serving_version == 1);
  // Persisted: a registry over the same store finds it.
  ModelRegistry other({}, StoreVersionLoader(*f.store), nullptr);
  auto v1 = other.Version(1);
  REQUIRE(v1);
  CHECK((*v1)->json() == f.models->Current()->json());

  const TrainingAttempt b = f.trainer->RetrainNow("manual");
  CHECK(b.outcome == TrainOutcome::kUnchanged);
  CHECK(b.version == 1);
  CHECK_FALSE(f.trainer->degraded());
  CHECK_THAT(f.metrics->Render(), Catch::Contains("smiled_model_degraded 0"));
}

TEST_CASE("trainer: a failed training keeps the previous model and says why", "[trainer]") {
  Fixture f(/*seed=*/true);
  REQUIRE(f.trainer->RetrainNow("startup").outcome == TrainOutcome::kPublished);
  const auto served = f.models->Current();
  // A face outside the bounds, stored past the parser (e.g. a database from before them):
  // under --scaling none it crashed every training with SIGSEGV.
  storage::Face bad;
  bad.id = "zz-extreme";
  bad.features = {0.0, 1e155, 0.0};
  REQUIRE(f.store->UpsertFaces({bad}));
  const TrainingAttempt a = f.trainer->RetrainNow("ingest");
  CHECK(a.outcome == TrainOutcome::kFailed);
  CHECK_THAT(a.reason, Catch::Contains("zz-extreme") && Catch::Contains("lip_corner_extension"));
  CHECK(a.version == served->version());
  CHECK(f.models->Current() == served);
  REQUIRE(f.trainer->degraded());
  CHECK_THAT(*f.trainer->degraded(), Catch::Contains("failed") && Catch::Contains("zz-extreme"));
  const TrainingStatus s = f.trainer->status();
  REQUIRE(s.last_attempt);
  CHECK(s.last_attempt->outcome == TrainOutcome::kFailed);
  CHECK(s.serving_version == served->version());
  const std::string m = f.metrics->Render();
  CHECK_THAT(m, Catch::Contains(R"(smiled_retrains_total{outcome="failed"} 1)"));
  CHECK_THAT(m, Catch::Contains("smiled_model_degraded 1"));
  // Restoring (a restart) serves the last good persisted model again.
  ModelRegistry restarted({}, StoreVersionLoader(*f.store), nullptr);
  Trainer again(*f.store, restarted, f.trainer->options(), nullptr, f.clock.clock());
  REQUIRE(again.RestoreLatest().ok());
  REQUIRE(restarted.Current());
  CHECK(restarted.Current()->version() == served->version());
  again.Stop();
}

TEST_CASE("trainer: face states follow the current model's bins", "[trainer]") {
  Fixture f(/*seed=*/true);
  REQUIRE(f.trainer->RetrainNow("startup").outcome == TrainOutcome::kPublished);
  auto faces = f.store->ListFaces();
  REQUIRE(faces);
  auto states = f.trainer->FaceStates(*faces);
  REQUIRE(states);
  int binned = 0;
  for (const FaceState& s : *states) binned += s.bin ? 1 : 0;
  CHECK(binned == static_cast<int>(f.models->Current()->document().faces.size()));
}

TEST_CASE("trainer: an insignificant retrain keeps serving; /readyz is 200 degraded", "[trainer]") {
  Fixture f(/*seed=*/true);
  REQUIRE(f.trainer->RetrainNow("startup").outcome == TrainOutcome::kPublished);
  const auto served = f.models->Current();
  // Other options over the same data and registry: nothing is significant at this alpha.
  TrainerOptions strict = f.trainer->options();
  strict.model.rebin.alpha = 1e-300;
  auto metrics = std::make_shared<Metrics>();
  Trainer trainer(*f.store, *f.models, strict, metrics, f.clock.clock());
  const TrainingAttempt a = trainer.RetrainNow("manual");
  CHECK(a.outcome == TrainOutcome::kInsignificant);
  CHECK_FALSE(a.rejected_k.empty());
  CHECK(f.models->Current() == served);
  REQUIRE(trainer.degraded());
  CHECK_THAT(*trainer.degraded(), Catch::Contains("insignificant"));
  CHECK_THAT(metrics->Render(),
             Catch::Contains(R"(smiled_retrains_total{outcome="insignificant"} 1)"));

  ServeConfig config;
  HttpServerOptions h;
  h.access_log = false;
  HttpServer server(h, metrics);
  RegisterOpsRoutes(server, ApiContext{&config, f.store.get(), f.models.get(), &trainer, nullptr,
                                       metrics, RandomSeedSource()});
  REQUIRE(server.Bind("127.0.0.1", 0).ok());
  std::thread thread([&] { (void)server.Listen(); });
  httplib::Client client("127.0.0.1", server.port());
  auto res = client.Get("/readyz");
  REQUIRE(res);
  CHECK(res->status == 200);
  const auto body = nlohmann::json::parse(res->body);
  CHECK(body["status"] == "degraded");
  CHECK(body["model_version"] == served->version());
  CHECK_THAT(body["reason"].get<std::string>(), Catch::Contains("no k in [2, 4]"));
  // A training that publishes again clears it.
  REQUIRE(f.trainer->RetrainNow("manual", /*force=*/true).outcome == TrainOutcome::kPublished);
  CHECK_FALSE(f.trainer->degraded());
  server.Stop();
  thread.join();
  trainer.Stop();
}
