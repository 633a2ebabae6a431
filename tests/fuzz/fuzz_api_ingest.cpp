// libFuzzer target: the JSON request mapping of POST /v1/responses and PUT /v1/faces/{id},
// through the real handlers (server/api/ingest_routes.cpp, see fuzz_api_env.h) on a real
// store: ParseJsonObject, field checks, FeaturesFromJson, the batch rules, the insert.
// Oracle: never a 5xx (other than 503) and every error is problem+json.
#include <cstddef>
#include <cstdint>
#include <memory>

#include "fuzz_api_env.h"

// The route file's registration function is renamed so that it cannot clash with the copy
// in smiled_server_lib (the target calls the handlers, not the registration).
#define RegisterIngestRoutes FuzzRegisterIngestRoutesUnused
#include "server/api/ingest_routes.cpp"  // NOLINT(bugprone-suspicious-include)
#undef RegisterIngestRoutes

namespace {

std::shared_ptr<smiled::server::IngestRoutes> Routes() {
  static std::shared_ptr<smiled::server::IngestRoutes> routes = [] {
    smiled::fuzz::ApiEnv& env = smiled::fuzz::Env();
    auto r = std::make_shared<smiled::server::IngestRoutes>(env.context);
    // Registration sets up the handlers' metrics; the server is never bound.
    static smiled::server::HttpServer server(smiled::server::HttpServerOptions{}, env.metrics);
    smiled::server::IngestRoutes::Register(server, r);
    return r;
  }();
  return routes;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto routes = Routes();
  {
    const smiled::server::HttpRequest req =
        smiled::fuzz::JsonRequest("POST", "/v1/responses", data, size);
    smiled::fuzz::CheckAnswer(routes->PostResponses(req), "POST /v1/responses");
  }
  {
    smiled::server::HttpRequest req = smiled::fuzz::JsonRequest("PUT", "/v1/faces/fz", data, size);
    req.path_params = {"fz"};
    smiled::fuzz::CheckAnswer(routes->PutFace(req), "PUT /v1/faces/{id}");
  }
  return 0;
}
