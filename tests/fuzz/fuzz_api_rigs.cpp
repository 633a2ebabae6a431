// libFuzzer target: the rig routes' request mapping through the real handlers
// (server/api/rig_routes.cpp and solve_routes.cpp, see fuzz_api_env.h): the first input
// byte picks
//   0: POST /v1/solve (inline compact rig + targets + options: ParseRigObject, ParseTargets,
//      ParseOptionsJson, ResolveOptions, the solver),
//   1: POST /v1/rigs with a compact JSON rig (stored in the fuzz store),
//   2: POST /v1/rigs with a model/gltf-binary body (InspectGlb, LoadGltfRig) and landmark
//      query parameters; the rest of the input is the body.
// Oracle: never a 5xx (other than 503) and every error is problem+json.
#include <cstddef>
#include <cstdint>
#include <memory>

#include "fuzz_api_env.h"

#define RegisterRigRoutes FuzzRegisterRigRoutesUnused
#define RegisterSolveRoutes FuzzRegisterSolveRoutesUnused
#include "server/api/rig_routes.cpp"    // NOLINT(bugprone-suspicious-include)
#include "server/api/solve_routes.cpp"  // NOLINT(bugprone-suspicious-include)
#undef RegisterSolveRoutes
#undef RegisterRigRoutes

namespace {

struct Routes {
  std::shared_ptr<smiled::server::RigRoutes> rigs;
  std::shared_ptr<smiled::server::rig_api::SolveRoutes> solve;
};

const Routes& GetRoutes() {
  static const Routes routes = [] {
    smiled::fuzz::ApiEnv& env = smiled::fuzz::Env();
    return Routes{std::make_shared<smiled::server::RigRoutes>(env.context),
                  std::make_shared<smiled::server::rig_api::SolveRoutes>(env.context)};
  }();
  return routes;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const Routes& routes = GetRoutes();
  const int mode = data[0] % 3;
  smiled::server::HttpRequest req =
      smiled::fuzz::JsonRequest("POST", mode == 0 ? "/v1/solve" : "/v1/rigs", data + 1, size - 1);
  if (mode == 0) {
    smiled::fuzz::CheckAnswer(routes.solve->SolveInline(req), "POST /v1/solve");
  } else if (mode == 1) {
    smiled::fuzz::CheckAnswer(routes.rigs->Create(req), "POST /v1/rigs (json)");
  } else {
    req.headers.clear();
    req.headers.emplace("content-type", "model/gltf-binary");
    req.query = {{"name", "fuzz"},           {"upper_lip", "0"},          {"lower_lip", "1"},
                 {"mouth_corner_left", "2"}, {"mouth_corner_right", "3"}, {"pupil_left", "4"},
                 {"pupil_right", "node:eye"}};
    smiled::fuzz::CheckAnswer(routes.rigs->Create(req), "POST /v1/rigs (glb)");
  }
  return 0;
}
