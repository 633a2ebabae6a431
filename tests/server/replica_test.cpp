// The replica's model feed (server/replica/) against an in-process primary: a real store
// seeded with the simulated survey, a trained model and the API routes on a loopback port;
// and against a hand-made primary that answers broken snapshots.
#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "server/api/api.h"
#include "server/http/auth.h"
#include "server/http/problem.h"
#include "server/metrics/metrics.h"
#include "server/replica/primary_client.h"
#include "server/replica/replica.h"
#include "server/replica/replica_routes.h"
#include "server/rigs/rig_cache.h"
#include "server/simulate/simulate.h"
#include "smiled/rig_io.h"

namespace fs = std::filesystem;
using namespace smiled::server;

namespace {

// A second simulated survey's participants renamed apart from the seeded one's: a
// participant rates a face once (issue 15), and "sim-p0001" of two surveys are two people.
void NewParticipants(simulate::SimulatedSurvey* survey, std::uint64_t seed) {
  for (auto& r : survey->responses) r.participant_id += "-s" + std::to_string(seed);
}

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

struct PrimaryOptions {
  simulate::SimulationOptions survey;
  std::vector<std::string> tokens;  // "role:token"; none = open mode
};

// A primary with the simulated demo survey, one trained model and a rig cache.
struct Primary {
  explicit Primary(const PrimaryOptions& options = {}) {
    std::string tmpl = (fs::temp_directory_path() / "smiled-replica-XXXXXX").string();
    REQUIRE(mkdtemp(tmpl.data()) != nullptr);
    dir = tmpl;
    storage::StoreOptions o;
    o.path = dir + "/smiled.db";
    o.synchronous = storage::Synchronous::kNormal;
    auto opened = storage::Store::Open(o);
    REQUIRE(opened);
    store = std::move(*opened);
    auto survey = simulate::Simulate(options.survey);
    REQUIRE(survey);
    REQUIRE(simulate::SeedIfEmpty(*store, *survey));
    models = std::make_unique<ModelRegistry>(ModelRegistryOptions{}, StoreVersionLoader(*store),
                                             metrics);
    trainer = std::make_unique<Trainer>(*store, *models, TrainerOptions{}, metrics);
    REQUIRE(trainer->RetrainNow("startup").outcome == TrainOutcome::kPublished);
    rigs = std::make_unique<RigCache>(*store, metrics);
    if (!options.tokens.empty()) {
      auto t = std::make_shared<TokenStore>();
      for (const std::string& spec : options.tokens) REQUIRE(t->AddFromSpec(spec).ok());
      http.server.SetTokens(t);
    }
    RegisterAllRoutes(http.server, ApiContext{&config, store.get(), models.get(), trainer.get(),
                                              rigs.get(), metrics, RandomSeedSource()});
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
  std::unique_ptr<RigCache> rigs;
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
  // Rig reads and generation (DESIGN §14); the rig list and writes stay on the primary.
  CHECK(ServedByReplica("GET", "/v1/rigs/{id}/smiles"));
  CHECK(ServedByReplica("GET", "/v1/rigs/{id}/animations"));
  CHECK(ServedByReplica("POST", "/v1/rigs/{id}/solve"));
  CHECK(ServedByReplica("GET", "/v1/rigs/{id}"));
  CHECK_FALSE(ServedByReplica("GET", "/v1/rigs"));
  CHECK_FALSE(ServedByReplica("POST", "/v1/rigs"));
  CHECK_FALSE(ServedByReplica("DELETE", "/v1/rigs/{id}"));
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
  NewParticipants(&*more, 99);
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

namespace {

// One fixed address in front of a primary that can be swapped for another (the probe:
// a primary replaced on the same address). With `strip`, it hides the lineage (GET
// /v1/model's "replication", the snapshots' X-Smiled-Lineage), as a primary of an earlier
// release would: then only the fingerprint tells two databases apart.
struct Proxy {
  explicit Proxy(const std::string& backend_url, bool strip_lineage = false)
      : strip(strip_lineage) {
    Point(backend_url);
    http.server.Route("GET", "/(.*)", PublicRoute(), [this](const HttpRequest& req) {
      std::shared_ptr<PrimaryClient> client;
      {
        std::lock_guard lock(mu);
        client = backend;
      }
      std::string path = req.path;
      if (!req.query_text.empty()) path += "?" + req.query_text;
      auto res = client->Get(path, req.Header("if-none-match").value_or(""));
      if (!res) return HttpResponse::Text(502, "text/plain", res.error().ToString());
      std::string body = res->body;
      if (strip && req.path == "/v1/model") {
        nlohmann::json doc = nlohmann::json::parse(body);
        doc.erase("replication");
        body = doc.dump();
      }
      HttpResponse r = HttpResponse::Json(res->status, body);
      if (!res->etag.empty()) r.headers.emplace_back("ETag", res->etag);
      if (!strip && !res->lineage.empty()) r.headers.emplace_back("X-Smiled-Lineage", res->lineage);
      return r;
    });
    http.Start();
  }
  void Point(const std::string& backend_url) {
    auto client = PrimaryClient::Create({backend_url, "", std::chrono::milliseconds(5000)});
    REQUIRE(client);
    std::lock_guard lock(mu);
    backend = std::move(*client);
  }
  const bool strip;
  std::mutex mu;
  std::shared_ptr<PrimaryClient> backend;  // GUARDED_BY(mu)
  Running http;
};

// A replica as `smiled serve --replica-of` wires it (app.cpp), serving HTTP on loopback;
// the poll is driven by the test (SyncOnce), not a thread.
struct ReplicaService {
  explicit ReplicaService(const std::string& primary_url, RigCacheOptions rig_options = {},
                          const std::string& token = "") {
    models = std::make_unique<ModelRegistry>(
        ModelRegistryOptions{}, [this](std::int64_t v) { return replica->FetchVersion(v); },
        metrics);
    rigs = std::make_unique<RigCache>(
        [this](const std::string& id) { return replica->FetchRig(id); }, metrics, rig_options);
    ReplicaOptions o;
    o.primary.base_url = primary_url;
    o.primary.token = token;
    config.replica_of = primary_url;  // as app.cpp configures a replica
    o.poll = std::chrono::milliseconds(50);
    o.max_backoff = std::chrono::milliseconds(400);
    auto client = PrimaryClient::Create(o.primary);
    REQUIRE(client);
    replica = std::make_unique<Replica>(o, std::move(*client), *models, metrics, SystemClock(),
                                        rigs.get());
    std::vector<RouteInfo> primary_routes;
    {
      // The primary's routes, from a server that never binds (as app.cpp lists them).
      HttpServer probe(HttpServerOptions{}, std::make_shared<Metrics>());
      ServeConfig c;
      RegisterAllRoutes(probe, ApiContext{&c, nullptr, nullptr, nullptr, nullptr,
                                          std::make_shared<Metrics>(), SeedSource{}});
      primary_routes = probe.Routes();
    }
    RegisterReplicaRoutes(http.server, ReplicaRoutesContext{replica.get(), models.get(), 1 << 20},
                          primary_routes);
    RegisterAllRoutes(http.server, ApiContext{&config, nullptr, models.get(), nullptr, rigs.get(),
                                              metrics, RandomSeedSource()});
    http.Start();
    auto self = PrimaryClient::Create({http.url(), "", std::chrono::milliseconds(30000)});
    REQUIRE(self);
    client_ = std::move(*self);
  }
  FetchedResponse Get(const std::string& path) const {
    auto r = client_->Get(path);
    REQUIRE(r);
    return *r;
  }
  ServeConfig config;
  std::shared_ptr<Metrics> metrics = std::make_shared<Metrics>();
  std::unique_ptr<ModelRegistry> models;
  std::unique_ptr<RigCache> rigs;
  std::unique_ptr<Replica> replica;
  Running http;
  std::unique_ptr<PrimaryClient> client_;
};

FetchedResponse GetFrom(const std::string& url, const std::string& path,
                        const std::string& token = "") {
  auto client = PrimaryClient::Create({url, token, std::chrono::milliseconds(30000)});
  REQUIRE(client);
  auto r = (*client)->Get(path);
  REQUIRE(r);
  return *r;
}

// Adds responses and retrains the primary: its next version.
std::int64_t NextVersion(Primary& p, std::uint64_t seed) {
  auto more = simulate::Simulate({.seed = seed, .participants = 40, .responses = 300});
  REQUIRE(more);
  NewParticipants(&*more, seed);
  REQUIRE(p.store->InsertResponses(more->responses));
  const TrainingAttempt a = p.trainer->RetrainNow("manual");
  REQUIRE(a.outcome == TrainOutcome::kPublished);
  return a.version;
}

nlohmann::json Json(const FetchedResponse& r) { return nlohmann::json::parse(r.body); }

}  // namespace

TEST_CASE("replica: a primary replaced by another database on the same address", "[replica]") {
  // Probe 1 and 2 of issue 17: the replica held versions 1..3 of database A; the primary's
  // address now answers with database B (the same survey, so even the same data), at
  // version 1. The replica must serve B's version 1, and answer 404 for 2 and 3.
  auto a = std::make_unique<Primary>();
  REQUIRE(a->models->Current()->version() == 1);
  REQUIRE(NextVersion(*a, 91) == 2);
  REQUIRE(NextVersion(*a, 92) == 3);
  Proxy proxy(a->http.url());
  ReplicaService r(proxy.http.url());
  REQUIRE(r.replica->SyncOnce().ok());
  REQUIRE(r.models->Current()->version() == 3);
  for (std::int64_t v : {1, 2}) REQUIRE(r.models->Version(v));  // pinned, as a game would
  const std::string lineage_a = a->store->lineage();
  CHECK(r.replica->status().lineage == lineage_a);
  CHECK(lineage_a.size() == 32);
  const FetchedResponse v1_a = r.Get("/v1/model/versions/1");
  REQUIRE(v1_a.status == 200);
  CHECK(v1_a.etag == GetFrom(a->http.url(), "/v1/model/versions/1").etag);
  CHECK(v1_a.lineage == lineage_a);

  auto b = std::make_unique<Primary>();
  CHECK(b->store->lineage() != lineage_a);
  proxy.Point(b->http.url());
  a.reset();
  REQUIRE(r.replica->SyncOnce().ok());
  const ReplicaStatus st = r.replica->status();
  CHECK(st.state == "synced");
  CHECK(st.lineage == b->store->lineage());
  CHECK(st.resyncs == 1);
  CHECK_THAT(st.last_resync_reason, Catch::Contains("lineage changed"));
  CHECK_THAT(st.last_resync_reason, Catch::Contains("resynced"));
  REQUIRE(r.models->Current()->version() == 1);
  CHECK(r.models->Current()->json() == b->models->Current()->json());

  // Version 1 is B's (its body and ETag), and 2, 3 are gone as on B.
  const FetchedResponse v1_b = r.Get("/v1/model/versions/1");
  REQUIRE(v1_b.status == 200);
  CHECK(v1_b.body == b->models->Current()->json());
  CHECK(v1_b.etag == GetFrom(b->http.url(), "/v1/model/versions/1").etag);
  CHECK(v1_b.etag != v1_a.etag);
  for (const char* v : {"2", "3"}) {
    INFO(v);
    CHECK(r.Get(std::string("/v1/model/versions/") + v).status == 404);
    CHECK(r.Get(std::string("/v1/smiles?level=High&model_version=") + v).status == 404);
    CHECK(GetFrom(b->http.url(), std::string("/v1/smiles?level=High&model_version=") + v).status ==
          404);
  }
  // Same seed, same answer as the new primary.
  CHECK(Json(r.Get("/v1/smiles?level=High&count=3&seed=5"))["smiles"] ==
        Json(GetFrom(b->http.url(), "/v1/smiles?level=High&count=3&seed=5"))["smiles"]);
  // /readyz says so.
  const nlohmann::json ready = Json(r.Get("/readyz"));
  CHECK_THAT(ready["checks"]["lineage"].get<std::string>(), Catch::Contains("lineage changed"));
  CHECK(ready["replica"]["resyncs"] == 1);
  CHECK(ready["replica"]["lineage"] == b->store->lineage());
  CHECK_THAT(r.metrics->Render(), Catch::Contains("smiled_replica_resyncs_total 1"));
  // In sync again: no further resync.
  REQUIRE(r.replica->SyncOnce().ok());
  CHECK(r.replica->status().resyncs == 1);
}

TEST_CASE("replica: a fingerprint change at the version it serves resyncs", "[replica]") {
  // A primary that publishes no lineage (an earlier release): another database is seen by
  // its version 1 having another fingerprint.
  auto a = std::make_unique<Primary>();
  Proxy proxy(a->http.url(), /*strip_lineage=*/true);
  ReplicaService r(proxy.http.url());
  REQUIRE(r.replica->SyncOnce().ok());
  REQUIRE(r.models->Current()->version() == 1);
  CHECK(r.replica->status().lineage.empty());
  const std::string fingerprint_a = r.models->Current()->fingerprint();

  auto b = std::make_unique<Primary>(PrimaryOptions{
      .survey = {.seed = 4242, .participants = 300, .responses = 3000}, .tokens = {}});
  REQUIRE(b->models->Current()->fingerprint() != fingerprint_a);
  proxy.Point(b->http.url());
  a.reset();
  REQUIRE(r.replica->SyncOnce().ok());
  CHECK(r.replica->status().resyncs == 1);
  CHECK_THAT(r.replica->status().last_resync_reason,
             Catch::Contains("fingerprint of version 1 changed"));
  CHECK(r.models->Current()->json() == b->models->Current()->json());
}

TEST_CASE("replica: serves rig smiles fetched once from the primary; deletion propagates",
          "[replica]") {
  Primary p(
      {.survey = {}, .tokens = {"admin:admin-secret-0123456789", "client:client-0123456789"}});
  auto rig = smiled::ParseCompactRig(R"({"name": "replicated", "control_points": {
      "upper_lip": [0, -4.30, 0.5], "lower_lip": [0, -4.32, 0.5],
      "mouth_corner_left": [2.3, -4.40, 0], "mouth_corner_right": [-2.3, -4.40, 0],
      "pupil_left": [3.25, 2.6, 0], "pupil_right": [-3.25, 2.6, 0]},
    "blendshapes": [
      {"name": "mouthSmileLeft", "deltas": {"mouth_corner_left": [0.6, 0.9, -0.3]}},
      {"name": "mouthSmileRight", "deltas": {"mouth_corner_right": [-0.6, 0.9, -0.3]}},
      {"name": "jawOpen", "deltas": {"lower_lip": [0, -1.6, -0.4]}}]})");
  REQUIRE(rig);
  auto registered = p.rigs->Register(*rig, "json");
  REQUIRE(registered);
  const std::string id = registered->rig->id;
  const std::string admin = "admin-secret-0123456789";

  // The full-content route is for admin tokens (the replicas') only.
  CHECK(GetFrom(p.http.url(), "/v1/rigs/" + id + "?include=content", "client-0123456789").status ==
        403);
  CHECK(GetFrom(p.http.url(), "/v1/rigs/" + id + "?include=nope", admin).status == 422);
  const FetchedResponse content =
      GetFrom(p.http.url(), "/v1/rigs/" + id + "?include=content", admin);
  REQUIRE(content.status == 200);
  CHECK(RigCache::RigId("json", Json(content)["content"].get<std::string>()) == id);

  ReplicaService r(p.http.url(), {}, admin);
  REQUIRE(r.replica->SyncOnce().ok());
  // format=gltf needs the primary's stored GLB: a 421 naming the primary, like every other
  // refusal of a replica, answered before the rig is looked up (nothing is fetched).
  const FetchedResponse gltf = r.Get("/v1/rigs/" + id + "/animations?level=High&format=gltf");
  CHECK(gltf.status == 421);
  CHECK(Json(gltf)["primary"] == p.http.url());
  CHECK(r.rigs->size() == 0);
  CHECK(r.Get("/v1/rigs/" + id + "/animations?level=High&format=obj").status == 422);
  const std::string smiles = "/v1/rigs/" + id + "/smiles?level=High&count=4&seed=11";
  const FetchedResponse from_primary = GetFrom(p.http.url(), smiles, "client-0123456789");
  REQUIRE(from_primary.status == 200);
  for (int i = 0; i < 3; ++i) {
    const FetchedResponse from_replica = r.Get(smiles);
    REQUIRE(from_replica.status == 200);
    CHECK(from_replica.body == from_primary.body);  // same seed, same bytes
  }
  CHECK(r.Get("/v1/rigs/" + id).body == GetFrom(p.http.url(), "/v1/rigs/" + id, admin).body);
  // Animations are a runtime call too: served from the same fetched rig.
  const std::string clips = "/v1/rigs/" + id + "/animations?level=High&count=2&seed=3&fps=24";
  const FetchedResponse clips_primary = GetFrom(p.http.url(), clips, "client-0123456789");
  REQUIRE(clips_primary.status == 200);
  const FetchedResponse clips_replica = r.Get(clips);
  REQUIRE(clips_replica.status == 200);
  CHECK(clips_replica.body == clips_primary.body);
  CHECK_THAT(r.metrics->Render(), Catch::Contains("smiled_replica_rig_fetches_total 1"));
  // The list and writes stay on the primary.
  CHECK(r.Get("/v1/rigs").status == 421);
  const FetchedResponse content_on_replica = r.Get("/v1/rigs/" + id + "?include=content");
  CHECK(content_on_replica.status == 421);
  CHECK(Json(content_on_replica)["primary"] == p.http.url());
  // An unknown id is the primary's 404.
  CHECK(r.Get("/v1/rigs/rig_" + std::string(60, 'a') + "/smiles?level=High").status == 404);

  // Deleted on the primary: not served after the next poll.
  REQUIRE(p.rigs->Delete(id).ok());
  CHECK(r.Get(smiles).status == 200);  // still held until the replica polls
  REQUIRE(r.replica->SyncOnce().ok());
  CHECK(r.rigs->size() == 0);
  CHECK(r.Get(smiles).status == 404);
}
