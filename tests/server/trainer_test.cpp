// Trainer (server/trainer/trainer.h) on a real store with a fake clock: what each outcome
// leaves serving and reports (status, degraded, metrics).
#include "server/trainer/trainer.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <httplib.h>
#include <spdlog/sinks/ringbuffer_sink.h>
#include <spdlog/spdlog.h>
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "server/api/api.h"
#include "server/metrics/metrics.h"
#include "server/simulate/random_survey.h"
#include "server/simulate/simulate.h"

namespace fs = std::filesystem;
using namespace smiled;
using namespace smiled::server;
using nlohmann::json;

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

// Every stored face moved to one point of facial space.
void CollapseFaces(storage::Store& store) {
  auto faces = store.ListFaces();
  REQUIRE(faces);
  std::vector<storage::Face> moved;
  for (const auto& f : *faces) {
    storage::Face face = f.face;
    face.features = FeatureVector(4.0, 0.43, 0.12);
    moved.push_back(face);
  }
  REQUIRE(store.UpsertFaces(moved));
}

// `face` rated with `qualities`, repeated `times` times.
void Rate(storage::Store& store, const std::string& face, const std::vector<int>& qualities,
          int times) {
  std::vector<storage::Response> rs;
  for (int k = 0; k < times; ++k) {
    for (std::size_t i = 0; i < qualities.size(); ++i) {
      storage::Response r;
      r.id = face + "-" + std::to_string(k) + "-" + std::to_string(i);
      r.face_id = face;
      r.participant_id = "p" + std::to_string(k) + "-" + std::to_string(i);
      r.quality = qualities[i];
      r.intent = "happy";
      r.created_at = "2026-12-19T10:00:00Z";
      rs.push_back(std::move(r));
    }
  }
  REQUIRE(store.InsertResponses(std::move(rs)));
}

// The 8 corners of the sweep's box, 4 faces at each (one per level): every face of a level
// has exactly the same mean, so the bins have zero within-bin spread (perfect separation),
// and every neighbourhood has a vote fraction of 0.25 < t (empty regions).
void SeedCorners(storage::Store& store) {
  const std::vector<std::vector<int>> level_ratings = {{1, 2}, {3, 4}, {5, 6}, {6, 7}};
  std::vector<storage::Face> faces;
  for (int corner = 0; corner < 8; ++corner) {
    for (int level = 0; level < 4; ++level) {
      storage::Face f;
      f.id = "c" + std::to_string(corner) + "-l" + std::to_string(level);
      f.features = FeatureVector(corner & 1 ? 16.0 : -8.0, corner & 2 ? 0.52 : 0.34,
                                 corner & 4 ? 0.24 : 0.0);
      faces.push_back(f);
    }
  }
  REQUIRE(store.UpsertFaces(faces));
  for (const auto& f : faces) {
    Rate(store, f.id, level_ratings[static_cast<std::size_t>(f.id.back() - '0')], 5);
  }
}

// A log sink that remembers the last messages, attached for the scope.
struct CapturedLog {
  CapturedLog() { spdlog::default_logger()->sinks().push_back(sink); }
  ~CapturedLog() {
    auto& sinks = spdlog::default_logger()->sinks();
    sinks.erase(std::remove(sinks.begin(), sinks.end(), sink), sinks.end());
  }
  // The level of the last message that contains `text`; off when none does.
  spdlog::level::level_enum LevelOf(const std::string& text) {
    spdlog::level::level_enum level = spdlog::level::off;
    for (const auto& m : sink->last_raw()) {
      if (std::string_view(m.payload.data(), m.payload.size()).find(text) != std::string::npos) {
        level = m.level;
      }
    }
    return level;
  }
  std::shared_ptr<spdlog::sinks::ringbuffer_sink_mt> sink =
      std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(32);
};

// A server with the ops and model routes over `f`'s store and registry and `trainer`, on
// an ephemeral port of 127.0.0.1, serving on a background thread for the object's life.
struct Routes {
  Routes(Fixture& f, Trainer& trainer, std::shared_ptr<Metrics> metrics)
      : server(Options(), metrics) {
    const ApiContext context{&config, f.store.get(), f.models.get(),    &trainer,
                             nullptr, metrics,       RandomSeedSource()};
    RegisterOpsRoutes(server, context);
    RegisterModelRoutes(server, context);
    REQUIRE(server.Bind("127.0.0.1", 0).ok());
    thread = std::thread([this] { (void)server.Listen(); });
  }
  ~Routes() {
    server.Stop();
    thread.join();
  }
  static HttpServerOptions Options() {
    HttpServerOptions h;
    h.access_log = false;
    return h;
  }
  httplib::Client Client() const {
    httplib::Client c("127.0.0.1", server.port());
    c.set_read_timeout(60, 0);
    return c;
  }
  ServeConfig config;
  HttpServer server;
  std::thread thread;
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

TEST_CASE("trainer: a data problem keeps the previous model and says why", "[trainer]") {
  Fixture f(/*seed=*/true);
  REQUIRE(f.trainer->RetrainNow("startup").outcome == TrainOutcome::kPublished);
  const auto served = f.models->Current();
  // A face outside the bounds, stored past the parser (e.g. a database from before them):
  // under --scaling none it crashed every training with SIGSEGV. A property of the data
  // (issue 19): a data problem naming the face, not a failure.
  storage::Face bad;
  bad.id = "zz-extreme";
  bad.features = {0.0, 1e155, 0.0};
  REQUIRE(f.store->UpsertFaces({bad}));
  const TrainingAttempt a = f.trainer->RetrainNow("ingest");
  CHECK(a.outcome == TrainOutcome::kDataProblem);
  CHECK_THAT(a.reason, Catch::Contains("zz-extreme") && Catch::Contains("lip_corner_extension"));
  CHECK(a.faces == std::vector<std::string>{"zz-extreme"});
  CHECK(a.faces_total == 1);
  CHECK(a.version == served->version());
  CHECK(f.models->Current() == served);
  REQUIRE(f.trainer->degraded());
  CHECK_THAT(*f.trainer->degraded(),
             Catch::Contains("data_problem") && Catch::Contains("zz-extreme"));
  const TrainingStatus s = f.trainer->status();
  REQUIRE(s.last_attempt);
  CHECK(s.last_attempt->outcome == TrainOutcome::kDataProblem);
  CHECK(s.serving_version == served->version());
  const std::string m = f.metrics->Render();
  CHECK_THAT(m, Catch::Contains(R"(smiled_retrains_total{outcome="data_problem"} 1)"));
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

  Routes routes(f, trainer, metrics);
  auto client = routes.Client();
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
  trainer.Stop();
}

TEST_CASE("trainer: a cancelled training publishes and persists nothing; retrain answers 503",
          "[trainer]") {
  Fixture f(/*seed=*/true);
  REQUIRE(f.trainer->RetrainNow("startup").outcome == TrainOutcome::kPublished);
  const auto served = f.models->Current();
  // New data, then a shutdown begins: the retrain it would have made is cancelled.
  auto metrics = std::make_shared<Metrics>();
  Trainer trainer(*f.store, *f.models, f.trainer->options(), metrics, f.clock.clock());
  trainer.Cancel();
  const TrainingAttempt a = trainer.RetrainNow("manual", /*force=*/true);
  CHECK(a.outcome == TrainOutcome::kCancelled);
  CHECK(a.reason == "cancelled: the server is stopping");
  CHECK(a.version == served->version());  // still serving it
  CHECK(f.models->Current() == served);
  auto latest = f.store->LatestModel();
  REQUIRE(latest);
  REQUIRE(*latest);
  CHECK((*latest)->version == served->version());  // nothing persisted
  CHECK_FALSE(trainer.degraded());                 // a shutdown is not a degradation
  const std::string m = metrics->Render();
  CHECK_THAT(m, Catch::Contains(R"(smiled_retrains_total{outcome="cancelled"} 1)"));
  CHECK_THAT(m, Catch::Contains("smiled_model_degraded 0"));

  trainer.Stop();
  // Through the route, on a survey with no model yet (a retrain of unchanged data answers
  // 200 "unchanged" before any training, cancelled or not).
  Fixture g(/*seed=*/true);
  g.trainer->Cancel();
  Routes routes(g, *g.trainer, g.metrics);
  auto client = routes.Client();
  auto res = client.Post("/v1/model/retrain");
  REQUIRE(res);
  CHECK(res->status == 503);
  CHECK(res->get_header_value("Content-Type") == "application/problem+json");
  CHECK(res->get_header_value("Retry-After") == "1");
  const auto body = nlohmann::json::parse(res->body);
  CHECK(body["title"] == "Training cancelled");
  CHECK(body["training"]["last_attempt"]["outcome"] == "cancelled");
  CHECK_FALSE(g.models->Current());
}

TEST_CASE("trainer: degenerate data: perfect separation publishes F = \"inf\" and restores",
          "[trainer]") {
  Fixture f(/*seed=*/false);
  Routes routes(f, *f.trainer, f.metrics);
  SeedCorners(*f.store);
  const TrainingAttempt a = f.trainer->RetrainNow("manual");
  INFO(a.reason);
  REQUIRE(a.outcome == TrainOutcome::kPublished);
  auto client = routes.Client();
  auto res = client.Get("/v1/model");
  REQUIRE(res);
  REQUIRE(res->status == 200);
  const json doc = json::parse(res->body);
  CHECK(doc["k"] == 4);
  CHECK(doc["anova"]["f"] == "inf");
  CHECK(doc["anova"]["p"] == 0.0);
  CHECK(doc["anova"]["ss_within"] == 0.0);
  CHECK(doc["anova"]["p_selection"].get<double>() == Approx(1.0 / 1000.0));
  REQUIRE(doc["posthoc"]["pairs"].size() == 6);
  for (const json& p : doc["posthoc"]["pairs"]) {
    CHECK(p["q"] == "inf");
    CHECK(p["p_adj"] == 0.0);
  }
  // The persisted version is served by number and rebuilt by a restart.
  res = client.Get("/v1/model/versions/" + std::to_string(a.version));
  REQUIRE(res);
  CHECK(res->status == 200);
  ModelRegistry restarted({}, StoreVersionLoader(*f.store), nullptr);
  Trainer again(*f.store, restarted, f.trainer->options(), nullptr, f.clock.clock());
  REQUIRE(again.RestoreLatest().ok());
  REQUIRE(restarted.Current());
  CHECK(restarted.Current()->version() == a.version);
  CHECK(restarted.Current()->json() == f.models->Current()->json());
  again.Stop();
}

TEST_CASE(
    "trainer: degenerate data: an empty positive region is the 422 empty-region, and /readyz says "
    "so",
    "[trainer]") {
  Fixture f(/*seed=*/false);
  Routes routes(f, *f.trainer, f.metrics);
  SeedCorners(*f.store);
  REQUIRE(f.trainer->RetrainNow("manual").outcome == TrainOutcome::kPublished);
  auto client = routes.Client();
  for (const char* query : {"level=High&count=3&seed=1", "level=None&count=3&min_confidence=0",
                            "level=Low&count=1&region=pvl"}) {
    INFO(query);
    const auto t0 = std::chrono::steady_clock::now();
    auto res = client.Get(std::string("/v1/smiles?") + query);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    REQUIRE(res);
    CHECK(res->status == 422);
    CHECK_FALSE(res->has_header("Retry-After"));
    const json body = json::parse(res->body);
    CHECK(body["type"] == "urn:smiled:problem:empty-region");
    CHECK_THAT(body["detail"].get<std::string>(), Catch::Contains("empty"));
    std::printf("empty region answered in %.1f ms (%s)\n", ms, query);
  }
  auto res = client.Get("/readyz");
  REQUIRE(res);
  CHECK(res->status == 200);
  const json ready = json::parse(res->body);
  CHECK(ready["status"] == "degraded");
  CHECK_THAT(
      ready["reason"].get<std::string>(),
      Catch::Contains("levels None, Low, Medium, High") && Catch::Contains("cannot generate"));
  CHECK(ready["checks"]["levels"]["High"] == "empty positive region at the defaults");
}

TEST_CASE(
    "trainer: degenerate data: faces at one point are a 409 data problem; the last model serves",
    "[trainer]") {
  Fixture f(/*seed=*/true);
  Routes routes(f, *f.trainer, f.metrics);
  REQUIRE(f.trainer->RetrainNow("startup").outcome == TrainOutcome::kPublished);
  const auto served = f.models->Current();
  auto client = routes.Client();
  auto before = client.Get("/readyz");
  REQUIRE(before);
  CHECK(json::parse(before->body)["status"] == "ready");  // the demo's levels all generate
  CollapseFaces(*f.store);
  CapturedLog log;
  auto res = client.Post("/v1/model/retrain");
  REQUIRE(res);
  CHECK(res->status == 409);
  CHECK_FALSE(res->has_header("Retry-After"));
  const json body = json::parse(res->body);
  CHECK(body["type"] == "urn:smiled:problem:data");
  const std::string detail = body["detail"].get<std::string>();
  CHECK_THAT(detail, Catch::Contains("stored faces lie at one point of facial space") &&
                         Catch::Contains("every feature is exactly equal"));
  CHECK_THAT(detail, !Catch::Contains("OUT_OF_RANGE") && !Catch::Contains("r: "));
  auto stored = f.store->ListFaces();
  REQUIRE(stored);
  const auto all = static_cast<std::int64_t>(stored->size());
  CHECK(body["face_count"] == all);
  REQUIRE(body["face_ids"].size() == std::min<std::size_t>(kMaxProblemFaces, all));
  std::vector<std::string> ids;
  for (const auto& s : *stored) ids.push_back(s.face.id);
  CHECK(body["face_ids"][0] == *std::min_element(ids.begin(), ids.end()));  // sorted by id
  CHECK(body["training"]["last_attempt"]["outcome"] == "data_problem");
  CHECK(body["training"]["last_attempt"]["face_ids"] == body["face_ids"]);
  CHECK(log.LevelOf("published nothing (data_problem)") == spdlog::level::warn);
  // The last good model keeps serving.
  CHECK(f.models->Current() == served);
  res = client.Get("/v1/smiles?level=High&count=2&seed=3");
  REQUIRE(res);
  CHECK(res->status == 200);
  CHECK(json::parse(res->body)["model_version"] == served->version());
  res = client.Get("/readyz");
  REQUIRE(res);
  CHECK(res->status == 200);
  const json ready = json::parse(res->body);
  CHECK(ready["status"] == "degraded");
  CHECK_THAT(ready["reason"].get<std::string>(), Catch::Contains("data_problem"));
  CHECK_THAT(f.metrics->Render(),
             Catch::Contains(R"(smiled_retrains_total{outcome="data_problem"} 1)"));
}

TEST_CASE("trainer: degenerate data: with no model yet, generation names the data problem (409)",
          "[trainer]") {
  Fixture f(/*seed=*/true);
  Routes routes(f, *f.trainer, f.metrics);
  CollapseFaces(*f.store);
  REQUIRE(f.trainer->RetrainNow("startup").outcome == TrainOutcome::kDataProblem);
  auto client = routes.Client();
  auto res = client.Get("/v1/smiles?level=High&count=2");
  REQUIRE(res);
  CHECK(res->status == 409);
  CHECK_FALSE(res->has_header("Retry-After"));
  const json body = json::parse(res->body);
  CHECK(body["type"] == "urn:smiled:problem:data");
  CHECK(body["face_ids"].size() == kMaxProblemFaces);
  CHECK_THAT(body["detail"].get<std::string>(), Catch::Contains("no model has been published"));
  res = client.Get("/readyz");
  REQUIRE(res);
  CHECK(res->status == 503);  // nothing to serve at all
}

// Issue 19 §2: at 2,000 faces the old fixed m = 8 left 3 of 4 levels with an empty region.
// The default m grows with each level's positives (DefaultM: max(8, ceil(P / 4))), so every
// level generates and /readyz is ready; an admin's explicit m is kept as given (and with
// m = 8 here /readyz names the levels that cannot generate).
TEST_CASE("trainer: at 2,000 simulated faces every level of the default model generates",
          "[trainer]") {
  Fixture f(/*seed=*/false);
  simulate::RandomSurveyOptions so;
  so.faces = 2000;
  auto survey = simulate::SimulateRandomSurvey(so);
  REQUIRE(survey);
  REQUIRE(f.store->UpsertFaces(survey->faces));
  REQUIRE(f.store->InsertResponses(survey->responses));
  // PVL alone: the perception model's covers and estimates would take ~75 s at this size.
  TrainerOptions options = f.trainer->options();
  options.model.fit_perception = false;
  Trainer trainer(*f.store, *f.models, options, f.metrics, f.clock.clock());
  const auto t0 = std::chrono::steady_clock::now();
  REQUIRE(trainer.RetrainNow("manual").outcome == TrainOutcome::kPublished);
  std::printf("2,000 faces: trained in %.2f s\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  const auto model = f.models->Current();
  REQUIRE(model);
  REQUIRE(model->labels().size() >= 2);
  const json doc = json::parse(model->json());
  CHECK(doc["pvl"]["defaults"]["m_rule"] == "positives");
  CHECK(doc["pvl"]["defaults"]["m"] == 8);
  CHECK(doc["pvl"]["defaults"]["m_divisor"] == 4);
  for (int level = 0; level < static_cast<int>(model->labels().size()); ++level) {
    const std::string& label = model->labels()[static_cast<std::size_t>(level)];
    INFO(label);
    const PvlLevelReport& report = model->level_report(level);
    const int positives = static_cast<int>(report.positives.size());
    CHECK(report.params.m == std::max(8, (positives + 3) / 4));
    CHECK(report.params.m_default);
    CHECK(report.kept.size() == static_cast<std::size_t>(report.params.m));
    CHECK(doc["pvl"]["levels"][label]["m"] == report.params.m);
    auto empty = model->PvlRegionEmpty(level, {});
    REQUIRE(empty);
    CHECK_FALSE(*empty);
    // A request's m is kept as given.
    PvlOverrides eight;
    eight.m = 8;
    auto params = model->Params(level, eight);
    REQUIRE(params);
    CHECK(params->m == 8);
    CHECK_FALSE(params->m_default);
  }
  Routes routes(f, trainer, f.metrics);
  auto client = routes.Client();
  auto res = client.Get("/readyz");
  REQUIRE(res);
  CHECK(res->status == 200);
  json ready = json::parse(res->body);
  CHECK(ready["status"] == "ready");
  for (const auto& [label, state] : ready["checks"]["levels"].items()) CHECK(state == "ok");
  res = client.Get("/v1/smiles?level=High&count=3&seed=1");
  REQUIRE(res);
  REQUIRE(res->status == 200);
  const json smiles = json::parse(res->body);
  CHECK(smiles["params"]["m_rule"] == "positives");
  CHECK(smiles["params"]["m"] == model->level_report(model->ResolveLevel("High").value()).params.m);

  // The admin's explicit m = 8 (--pvl-m 8) is kept: the old emptiness, named by /readyz.
  TrainerOptions fixed = options;
  fixed.model.pvl.m = 8;
  Trainer admin(*f.store, *f.models, fixed, nullptr, f.clock.clock());
  REQUIRE(admin.RetrainNow("manual").outcome == TrainOutcome::kPublished);
  const auto eight = f.models->Current();
  REQUIRE(eight != model);
  int empty_levels = 0;
  for (int level = 0; level < static_cast<int>(eight->labels().size()); ++level) {
    CHECK(eight->level_report(level).params.m == 8);
    CHECK_FALSE(eight->level_report(level).params.m_default);
    empty_levels += *eight->PvlRegionEmpty(level, {}) ? 1 : 0;
  }
  CHECK(json::parse(eight->json())["pvl"]["defaults"]["m_rule"] == "fixed");
  std::printf("2,000 faces, m = 8: %d of %zu levels empty\n", empty_levels, eight->labels().size());
  CHECK(empty_levels > 0);
  res = client.Get("/readyz");
  REQUIRE(res);
  ready = json::parse(res->body);
  CHECK(ready["status"] == "degraded");
  CHECK_THAT(ready["reason"].get<std::string>(), Catch::Contains("cannot generate"));
  admin.Stop();
  trainer.Stop();
}
