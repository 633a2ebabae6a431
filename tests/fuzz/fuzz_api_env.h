// tests/fuzz/fuzz_api_env.h — what the handler-level fuzz targets share: a real Store on a
// scratch directory (tmpfs when available), a Trainer that never retrains on its own, a
// RigCache, and the ApiContext the route classes take. Built once per process and never
// destroyed (libFuzzer exits without unwinding; the store's writer thread keeps running).
//
// The route classes (IngestRoutes, RigRoutes) are private to server/api/*.cpp, and
// HttpServer has no in-process dispatch, so each target #includes its route file and calls
// the handler methods directly with an HttpRequest built from the input — the exact code
// `smiled serve` runs after the edge has framed the request.
#ifndef SMILED_TESTS_FUZZ_FUZZ_API_ENV_H_
#define SMILED_TESTS_FUZZ_FUZZ_API_ENV_H_

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include <spdlog/spdlog.h>
#include <unistd.h>

#include "server/api/api.h"
#include "server/config.h"
#include "server/http/http.h"
#include "server/metrics/metrics.h"
#include "server/rigs/rig_cache.h"
#include "server/storage/store.h"
#include "server/trainer/trainer.h"

namespace smiled::fuzz {

struct ApiEnv {
  server::ServeConfig config;
  std::unique_ptr<server::storage::Store> store;
  std::unique_ptr<server::ModelRegistry> models;
  std::unique_ptr<server::Trainer> trainer;
  std::unique_ptr<server::RigCache> rigs;
  std::shared_ptr<server::Metrics> metrics = std::make_shared<server::Metrics>();
  server::ApiContext context;
};

[[noreturn]] inline void Die(const std::string& what) {
  std::fprintf(stderr, "fuzz env: %s\n", what.c_str());
  std::abort();
}

inline ApiEnv& Env() {
  static ApiEnv* env = [] {
    spdlog::set_level(spdlog::level::off);
    auto* e = new ApiEnv();
    std::string dir = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
    if (const char* t = std::getenv("SMILED_FUZZ_TMP")) dir = t;
    std::string tmpl = dir + "/smiled-fuzz.XXXXXX";
    if (mkdtemp(tmpl.data()) == nullptr) Die("mkdtemp failed in " + dir);
    server::storage::StoreOptions so;
    so.path = tmpl + "/fuzz.db";
    so.synchronous = server::storage::Synchronous::kNormal;
    so.quick_check = false;
    auto store = server::storage::Store::Open(so);
    if (!store) Die(store.error().ToString());
    e->store = std::move(*store);
    // Faces the inputs can name, so that valid batches reach the insert.
    std::vector<server::storage::Face> faces;
    for (int i = 0; i < 4; ++i) {
      server::storage::Face f;
      f.id = "f00" + std::to_string(i);
      f.label = "fuzz";
      f.features = {2.0 * i, 0.1 + 0.1 * i, 0.05 * i};
      faces.push_back(f);
    }
    if (auto r = e->store->UpsertFaces(faces); !r) Die(r.error().ToString());
    server::TrainerOptions to;
    to.debounce.quiet = std::chrono::hours(24);
    to.debounce.max_staleness = std::chrono::hours(48);
    e->models = std::make_unique<server::ModelRegistry>(
        server::ModelRegistryOptions{}, server::StoreVersionLoader(*e->store), e->metrics);
    e->trainer = std::make_unique<server::Trainer>(*e->store, *e->models, to, e->metrics);
    e->rigs = std::make_unique<server::RigCache>(*e->store, e->metrics);
    auto next = std::make_shared<std::uint64_t>(0);  // one fuzz thread: seeds 1, 2, 3, ...
    e->context = server::ApiContext{
        &e->config,    e->store.get(), e->models.get(),           e->trainer.get(),
        e->rigs.get(), e->metrics,     [next] { return ++*next; }};
    // Remove the scratch files at exit; the process is going away anyway.
    static const std::string cleanup = tmpl;
    std::atexit([] {
      const std::string cmd = "rm -rf '" + cleanup + "'";
      if (std::system(cmd.c_str()) != 0)
        std::fprintf(stderr, "could not remove %s\n", cleanup.c_str());
    });
    return e;
  }();
  return *env;
}

inline server::HttpRequest JsonRequest(std::string method, std::string path,
                                       const std::uint8_t* data, std::size_t size) {
  server::HttpRequest r;
  r.method = std::move(method);
  r.path = std::move(path);
  r.headers.emplace("content-type", "application/json");
  r.body.assign(reinterpret_cast<const char*>(data), size);
  r.remote_addr = "127.0.0.1";
  r.request_id = "fuzz";
  r.role = server::Role::kAdmin;
  return r;
}

// Bad input is a 4xx; a 5xx (other than 503 for a storage fault) or a non-problem error
// body is a bug (DESIGN §6: "never a 500 for bad input").
inline void CheckAnswer(const server::HttpResponse& res, const char* route) {
  if (res.status >= 500 && res.status != 503) {
    std::fprintf(stderr, "%s answered %d: %s\n", route, res.status, res.body.c_str());
    std::abort();
  }
  if (res.status >= 400 && res.content_type != "application/problem+json") {
    std::fprintf(stderr, "%s answered %d with content type '%s'\n", route, res.status,
                 res.content_type.c_str());
    std::abort();
  }
  if (res.status < 100 || res.status > 599) {
    std::fprintf(stderr, "%s answered status %d\n", route, res.status);
    std::abort();
  }
}

}  // namespace smiled::fuzz

#endif  // SMILED_TESTS_FUZZ_FUZZ_API_ENV_H_
