// tests/server/route_test_service.h — the in-process service the rig route tests
// (rig_routes_test.cpp, facecap_routes_test.cpp) drive over HTTP: a store on a scratch
// directory seeded with the simulated demo survey, a trained model, a rig cache and an
// HttpServer with the model and rig routes, listening on an ephemeral port of 127.0.0.1 on
// a background thread.
//
// Building one trains a model (a few seconds), so each test file keeps a single instance in
// a function-local static and its tests use distinct rigs. Construction fails the current
// Catch2 test (REQUIRE) when any step does. The accessors may be used from any thread while
// the server runs; destruction stops the server and the trainer and removes the directory.
//
// Include this after every Eigen-using header: httplib.h pulls in <resolv.h>, whose `_res`
// macro breaks Eigen's declarations.
#ifndef SMILED_TESTS_SERVER_ROUTE_TEST_SERVICE_H_
#define SMILED_TESTS_SERVER_ROUTE_TEST_SERVICE_H_

#include <unistd.h>

#include <atomic>
#include <ctime>
#include <filesystem>
#include <memory>
#include <string>
#include <system_error>
#include <thread>
#include <utility>

#include <catch2/catch.hpp>

#include "server/api/api.h"
#include "server/config.h"
#include "server/http/auth.h"
#include "server/http/http_server.h"
#include "server/metrics/metrics.h"
#include "server/rigs/rig_cache.h"
#include "server/simulate/simulate.h"
#include "server/storage/store.h"
#include "server/trainer/trainer.h"

#include <httplib.h>

namespace smiled::test {

struct RouteTestServiceOptions {
  // mkdtemp(3) template of the scratch directory, under the system temp directory.
  std::string dir_template = "smiled-routes-XXXXXX";
  // Read timeout of the clients Client() returns, in seconds.
  std::time_t read_timeout_s = 60;
  // Also register the ingest routes (faces, survey, responses).
  bool ingest_routes = false;
  // Bearer tokens, "role:token[,role:token...]" (auth.h); empty: the open development mode.
  std::string tokens = {};
};

class RouteTestService {
 public:
  explicit RouteTestService(const RouteTestServiceOptions& options)
      : read_timeout_s_(options.read_timeout_s) {
    namespace fs = std::filesystem;
    std::string tmpl = (fs::temp_directory_path() / options.dir_template).string();
    REQUIRE(mkdtemp(tmpl.data()) != nullptr);
    dir_ = tmpl;
    server::storage::StoreOptions o;
    o.path = dir_ + "/smiled.db";
    o.synchronous = server::storage::Synchronous::kNormal;
    auto store = server::storage::Store::Open(o);
    REQUIRE(store);
    store_ = std::move(*store);
    auto survey = server::simulate::Simulate();
    REQUIRE(survey);
    REQUIRE(server::simulate::SeedIfEmpty(*store_, *survey));
    metrics_ = std::make_shared<server::Metrics>();
    models_ = std::make_unique<server::ModelRegistry>(
        server::ModelRegistryOptions{}, server::StoreVersionLoader(*store_), metrics_);
    trainer_ =
        std::make_unique<server::Trainer>(*store_, *models_, server::TrainerOptions{}, metrics_);
    REQUIRE(trainer_->RetrainNow("startup").outcome == server::TrainOutcome::kPublished);
    rigs_ = std::make_unique<server::RigCache>(*store_, metrics_);
    // Requests without a seed get 1, 2, 3, ... (deterministic, thread-safe).
    auto next = std::make_shared<std::atomic<std::uint64_t>>(0);
    context_ = server::ApiContext{
        &config_, store_.get(), models_.get(), trainer_.get(), rigs_.get(), metrics_, [next] {
          return ++*next;
        }};
    server::HttpServerOptions h;
    h.threads = 4;
    h.access_log = false;
    server_ = std::make_unique<server::HttpServer>(h, metrics_);
    server::RegisterModelRoutes(*server_, context_);
    server::RegisterRigRoutes(*server_, context_);
    if (options.ingest_routes) server::RegisterIngestRoutes(*server_, context_);
    if (!options.tokens.empty()) {
      auto tokens = std::make_shared<server::TokenStore>();
      REQUIRE(tokens->AddFromSpec(options.tokens).ok());
      server_->SetTokens(std::move(tokens));
    }
    REQUIRE(server_->Bind("127.0.0.1", 0).ok());
    thread_ = std::thread([this] { (void)server_->Listen(); });
  }

  RouteTestService(const RouteTestService&) = delete;
  RouteTestService& operator=(const RouteTestService&) = delete;

  ~RouteTestService() {
    server_->Stop();
    if (thread_.joinable()) thread_.join();
    trainer_->Stop();
    store_->Close();
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }

  // A client of the server: 5 s connection timeout, the options' read timeout.
  httplib::Client Client() const {
    httplib::Client c("127.0.0.1", server_->port());
    c.set_connection_timeout(5, 0);
    c.set_read_timeout(read_timeout_s_, 0);
    return c;
  }
  server::storage::Store& store() { return *store_; }
  server::Trainer& trainer() { return *trainer_; }
  server::ModelRegistry& models() { return *models_; }
  server::RigCache& rigs() { return *rigs_; }
  server::Metrics& metrics() { return *metrics_; }
  // The routes read it per request: change it only while no request is in flight.
  server::ServeConfig& config() { return config_; }

 private:
  std::time_t read_timeout_s_;
  std::string dir_;
  server::ServeConfig config_;
  std::unique_ptr<server::storage::Store> store_;
  std::shared_ptr<server::Metrics> metrics_;
  std::unique_ptr<server::ModelRegistry> models_;
  std::unique_ptr<server::Trainer> trainer_;
  std::unique_ptr<server::RigCache> rigs_;
  server::ApiContext context_;
  std::unique_ptr<server::HttpServer> server_;
  std::thread thread_;
};

}  // namespace smiled::test

#endif  // SMILED_TESTS_SERVER_ROUTE_TEST_SERVICE_H_
