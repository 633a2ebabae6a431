// The replica's model feed (server/replica/) against an in-process primary: a real store
// seeded with the simulated survey, a trained model and the API routes on a loopback port;
// and against a hand-made primary that answers broken snapshots.
#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>

#include <catch2/catch.hpp>

#include "server/api/api.h"
#include "server/http/problem.h"
#include "server/metrics/metrics.h"
#include "server/replica/primary_client.h"
#include "server/replica/replica.h"
#include "server/replica/replica_routes.h"
#include "server/simulate/simulate.h"

namespace fs = std::filesystem;
using namespace smiled::server;

namespace {

// An HttpServer on 127.0.0.1:<ephemeral> served from a thread until destroyed.
struct Running {
  explicit Running(HttpServerOptions options = {}) : server(options, std::make_shared<Metrics>()) {}
  void Start() {
    REQUIRE(server.Bind("127.0.0.1", 0).ok());
    thread = std::thread([this] { (void)server.Listen(); });
  }
  ~Running() {
    server.Stop();
    if (thread.joinable()) thread.join();
  }
  std::string url() const { return "http://127.0.0.1:" + std::to_string(server.port()); }
  HttpServer server;
  std::thread thread;
};

// A primary with the simulated demo survey and one trained model.
struct Primary {
  Primary() {
    std::string tmpl = (fs::temp_directory_path() / "smiled-replica-XXXXXX").string();
    REQUIRE(mkdtemp(tmpl.data()) != nullptr);
    dir = tmpl;
    storage::StoreOptions o;
    o.path = dir + "/smiled.db";
    o.synchronous = storage::Synchronous::kNormal;
    auto opened = storage::Store::Open(o);
    REQUIRE(opened);
    store = std::move(*opened);
    auto survey = simulate::Simulate();
    REQUIRE(survey);
    REQUIRE(simulate::SeedIfEmpty(*store, *survey));
    models = std::make_unique<ModelRegistry>(ModelRegistryOptions{}, StoreVersionLoader(*store),
                                             metrics);
    trainer = std::make_unique<Trainer>(*store, *models, TrainerOptions{}, metrics);
    REQUIRE(trainer->RetrainNow("startup").outcome == TrainOutcome::kPublished);
    RegisterAllRoutes(http.server, ApiContext{&config, store.get(), models.get(), trainer.get(),
                                              nullptr, metrics, RandomSeedSource()});
    http.Start();
  }
  ~Primary() {
    trainer->Stop();
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
  std::string dir;
  ServeConfig config;
  std::shared_ptr<Metrics> metrics = std::make_shared<Metrics>();
  std::unique_ptr<storage::Store> store;
  std::unique_ptr<ModelRegistry> models;
  std::unique_ptr<Trainer> trainer;
  Running http;
};

std::unique_ptr<Replica> MakeReplica(const std::string& url, ModelRegistry& holder) {
  ReplicaOptions o;
  o.primary.base_url = url;
  o.primary.timeout = std::chrono::milliseconds(2000);
  o.poll = std::chrono::milliseconds(50);
  o.max_backoff = std::chrono::milliseconds(400);
  REQUIRE(o.Validate().ok());
  auto client = PrimaryClient::Create(o.primary);
  REQUIRE(client);
  return std::make_unique<Replica>(o, std::move(*client), holder, std::make_shared<Metrics>());
}

}  // namespace

TEST_CASE("replica: the primary URL is checked", "[replica]") {
  CHECK(PrimaryClient::Create({"http://primary:8080", "", {}}));
  CHECK(PrimaryClient::Create({"https://lb.example/smiled/", "", {}}));
  CHECK(PrimaryClient::Create({"http://[::1]:8080", "", {}}));
  for (const char* bad : {"primary:8080", "ftp://x", "http://", "http://a b", ""}) {
    INFO(bad);
    auto c = PrimaryClient::Create({bad, "", {}});
    REQUIRE_FALSE(c);
    CHECK(c.error().field() == "--replica-of");
  }
}

TEST_CASE("replica: which routes a replica serves", "[replica]") {
  CHECK(ServedByReplica("GET", "/v1/smiles"));
  CHECK(ServedByReplica("POST", "/v1/solve"));
  CHECK(ServedByReplica("GET", "/v1/model/versions/{v}"));
  CHECK(ServedByReplica("GET", "/v1/predict"));  // issue 13: the perception model's snapshot
  CHECK(ServedByReplica("POST", "/v1/predict"));
  // The LOO calibration reads only the model registry (a probe found it refused with 421).
  CHECK(ServedByReplica("GET", "/v1/model/calibration"));
  CHECK_FALSE(ServedByReplica("POST", "/v1/responses"));
  CHECK_FALSE(ServedByReplica("GET", "/v1/model/versions"));
  CHECK_FALSE(ServedByReplica("GET", "/v1/rigs/{id}/smiles"));
  CHECK_FALSE(ServedByReplica("POST", "/v1/model/retrain"));
}

TEST_CASE("replica: syncs from a primary, follows it, survives its death", "[replica]") {
  auto primary = std::make_unique<Primary>();
  std::unique_ptr<Replica> replica;
  ModelRegistry holder(
      ModelRegistryOptions{}, [&](std::int64_t v) { return replica->FetchVersion(v); },
      std::make_shared<Metrics>());
  replica = MakeReplica(primary->http.url(), holder);
  CHECK(replica->status().state == "waiting");
  REQUIRE(!holder.Current());

  const smiled::Status first = replica->SyncOnce();
  REQUIRE(first.ok());
  const auto served = holder.Current();
  const auto original = primary->models->Current();
  REQUIRE(served);
  CHECK(served->version() == original->version());
  CHECK(served->json() == original->json());
  CHECK(replica->status().state == "synced");
  CHECK(replica->status().last_sync_at.back() == 'Z');

  // The same document samples the same points for the same seed.
  auto a = original->Sample(3, 20, 42, {});
  auto b = served->Sample(3, 20, 42, {});
  REQUIRE(a);
  REQUIRE(b);
  CHECK(a->points == b->points);

  // In sync: nothing is fetched or republished.
  REQUIRE(replica->SyncOnce().ok());
  CHECK(holder.Current() == served);

  // A new version on the primary is picked up.
  auto more = simulate::Simulate({.seed = 99, .participants = 40, .responses = 300});
  REQUIRE(more);
  REQUIRE(primary->store->InsertResponses(more->responses));
  const TrainingAttempt next = primary->trainer->RetrainNow("manual");
  REQUIRE(next.outcome == TrainOutcome::kPublished);
  REQUIRE(replica->SyncOnce().ok());
  CHECK(holder.Current()->version() == next.version);
  // The old version stays reachable (pinned cache), as on the primary.
  auto old = holder.Version(served->version());
  REQUIRE(old);
  CHECK((*old)->json() == served->json());

  // The primary goes away: errors, no unpublish, "stale", and it still serves.
  primary.reset();
  const smiled::Status down = replica->SyncOnce();
  CHECK(down.code() == smiled::StatusCode::kUnavailable);
  REQUIRE(holder.Current());
  CHECK(holder.Current()->version() == next.version);
  const ReplicaStatus st = replica->status();
  CHECK(st.state == "stale");
  CHECK(st.consecutive_failures == 1);
  CHECK_FALSE(st.last_error.empty());
  // A version it does not hold cannot be fetched now.
  CHECK(holder.Version(9999).error().code() == smiled::StatusCode::kUnavailable);
}

TEST_CASE("replica: a broken snapshot is rejected once and not downloaded again", "[replica]") {
  Running fake;
  std::atomic<int> full_downloads{0};
  std::atomic<int> not_modified{0};
  fake.server.Route("GET", "/v1/model", PublicRoute(), [](const HttpRequest&) {
    return HttpResponse::Json(200, R"({"version": 5, "training": {}})");
  });
  fake.server.Route("GET", "/v1/model/versions/5", PublicRoute(), [&](const HttpRequest& req) {
    if (req.Header("if-none-match") == std::string("\"v5-x\"")) {
      ++not_modified;
      return HttpResponse::Text(304, "application/json", "").WithHeader("ETag", "\"v5-x\"");
    }
    ++full_downloads;
    return HttpResponse::Json(200, R"({"version": 5, "bins": "not a model"})")
        .WithHeader("ETag", "\"v5-x\"");
  });
  fake.Start();

  ModelRegistry holder(ModelRegistryOptions{}, nullptr, std::make_shared<Metrics>());
  auto replica = MakeReplica(fake.url(), holder);
  const smiled::Status s1 = replica->SyncOnce();
  CHECK(s1.code() == smiled::StatusCode::kDataLoss);
  CHECK_THAT(s1.message(), Catch::Contains("snapshot 5 rejected"));
  const smiled::Status s2 = replica->SyncOnce();
  CHECK(s2.code() == smiled::StatusCode::kDataLoss);
  CHECK_THAT(s2.message(), Catch::Contains("still rejected"));
  CHECK(full_downloads == 1);
  CHECK(not_modified == 1);
  CHECK(!holder.Current());
  CHECK(replica->status().state == "waiting");
  CHECK(replica->status().consecutive_failures == 2);
}

TEST_CASE("replica: the poll thread publishes and stops promptly", "[replica]") {
  Primary primary;
  ModelRegistry holder(ModelRegistryOptions{}, nullptr, std::make_shared<Metrics>());
  auto replica = MakeReplica(primary.http.url(), holder);
  replica->Start();
  for (int i = 0; i < 100 && !holder.Current(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  REQUIRE(holder.Current());
  CHECK(holder.Current()->version() == primary.models->Current()->version());
  const auto t0 = std::chrono::steady_clock::now();
  replica->Stop();
  CHECK(std::chrono::steady_clock::now() - t0 < std::chrono::seconds(1));
}
