// server/api/animation_routes.h — GET /v1/rigs/{id}/animations (DESIGN §13): rig smiles
// played over time, one clip per sampled smile (smiled/animation.h), in JSON, or with
// format=gltf as the rig's own GLB with one glTF animation per clip (smiled/gltf_write.h).
#ifndef SMILED_SERVER_API_ANIMATION_ROUTES_H_
#define SMILED_SERVER_API_ANIMATION_ROUTES_H_

#include <cstddef>
#include <cstdint>

#include <nlohmann/json.hpp>

#include "server/api/api.h"
#include "smiled/animation.h"

namespace smiled::server {

// Defaults and bounds of the animation query (proto/openapi.json).
inline constexpr double kDefaultFps = 30.0;
inline constexpr double kDefaultOnsetMs = 400.0;
inline constexpr double kDefaultHoldMs = 500.0;
inline constexpr double kDefaultOffsetMs = 600.0;
inline constexpr double kDefaultAsymmetryMs = 125.0;
inline constexpr double kMaxAsymmetryMs = 1000.0;
// count × frames × the rig's blendshapes may not exceed this (about 20 MB of JSON).
inline constexpr std::uint64_t kMaxAnimationValues = 1'000'000;
// The random stream of the clip delays (seed of the request, this stream): independent of
// the sampler's draws, so animations and rig smiles of one seed have the same points.
inline constexpr std::uint64_t kAnimationDelayStream = 0x616e696d;  // "anim"

// The "delay", "times" and "weights" members of one clip of the answer.
nlohmann::json ClipJson(const Clip& clip, const ClipDelay& delay);

// Called by RegisterRigRoutes.
void RegisterAnimationRoutes(HttpServer& server, const ApiContext& context);

}  // namespace smiled::server

#endif  // SMILED_SERVER_API_ANIMATION_ROUTES_H_
