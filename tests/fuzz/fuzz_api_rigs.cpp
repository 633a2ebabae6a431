// libFuzzer target: the rig routes' request mapping through the real handlers
// (server/api/rig_routes.cpp, see fuzz_api_env.h): the first input byte picks
//   0: POST /v1/solve (inline compact rig + targets + options: ParseRigObject, ParseTargets,
//      ParseOptionsJson, ResolveOptions, the solver),
//   1: POST /v1/rigs with a compact JSON rig (stored in the fuzz store),
//   2: POST /v1/rigs with a model/gltf-binary body (PeekGlb, LoadGltfRig) and landmark
//      query parameters; the rest of the input is the body.
// Oracle: never a 5xx (other than 503) and every error is problem+json.
#include <cstddef>
#include <cstdint>
#include <memory>

#include "fuzz_api_env.h"

#define RegisterRigRoutes FuzzRegisterRigRoutesUnused
#include "server/api/rig_routes.cpp"  // NOLINT(bugprone-suspicious-include)
#undef RegisterRigRoutes

namespace {

std::shared_ptr<smiled::server::RigRoutes> Routes() {
  static std::shared_ptr<smiled::server::RigRoutes> routes = [] {
    smiled::fuzz::ApiEnv& env = smiled::fuzz::Env();
    auto r = std::make_shared<smiled::server::RigRoutes>(env.context);
    static smiled::server::HttpServer server(smiled::server::HttpServerOptions{}, env.metrics);
    smiled::server::RigRoutes::Register(server, r, env.config.max_body_bytes);
    return r;
  }();
  return routes;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const auto routes = Routes();
  const int mode = data[0] % 3;
  smiled::server::HttpRequest req =
      smiled::fuzz::JsonRequest("POST", mode == 0 ? "/v1/solve" : "/v1/rigs", data + 1, size - 1);
  if (mode == 0) {
    smiled::fuzz::CheckAnswer(routes->SolveInline(req), "POST /v1/solve");
  } else if (mode == 1) {
    smiled::fuzz::CheckAnswer(routes->Create(req), "POST /v1/rigs (json)");
  } else {
    req.headers.clear();
    req.headers.emplace("content-type", "model/gltf-binary");
    req.query = {{"name", "fuzz"},           {"upper_lip", "0"},          {"lower_lip", "1"},
                 {"mouth_corner_left", "2"}, {"mouth_corner_right", "3"}, {"pupil_left", "4"},
                 {"pupil_right", "node:eye"}};
    smiled::fuzz::CheckAnswer(routes->Create(req), "POST /v1/rigs (glb)");
  }
  return 0;
}
