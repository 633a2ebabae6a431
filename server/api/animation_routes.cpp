// GET /v1/rigs/{id}/animations (animation_routes.h; DESIGN §13): the rig smiles of GET
// /v1/rigs/{id}/smiles (the same sampling and the same default smile solve), each played as
// a clip neutral → apex → hold → release on core's time profile (smiled/animation.h), with
// one side delayed by a random amount below asymmetry_ms.
//
// Everything is checked before any work: the timing (422 naming the field), then the size
// of the answer (count × frames × the rig's blendshapes bounded by kMaxAnimationValues),
// then sampling and solving. The delays come from the request's seed on their own stream,
// so the same rig, model version and seed give byte-identical answers.
//
// format=gltf answers model/gltf-binary instead: the GLB the rig was registered from (kept
// in the store, rig_assets) with the same clips as glTF animations on the mesh's morph
// weights (smiled/gltf_write.h), under the same size bound (every morph target counts).
#include "server/api/animation_routes.h"

#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "server/api/api_util.h"
#include "server/api/generation.h"
#include "server/api/rig_request.h"
#include "server/api/rig_solve.h"
#include "server/model/model_json.h"
#include "server/rigs/rig_cache.h"
#include "smiled/animation.h"
#include "smiled/gltf_write.h"
#include "smiled/random.h"

namespace smiled::server {
namespace {

using nlohmann::json;

struct AnimationQuery {
  ClipTiming timing;
  double asymmetry_ms = kDefaultAsymmetryMs;
};

// A millisecond parameter: its value, or `fallback` when absent; the error names it.
Result<double> QueryMs(const HttpRequest& req, const char* name, double fallback, bool zero_ok,
                       double max) {
  auto v = QueryDouble(req, name, 0.0, max, /*min_exclusive=*/!zero_ok);
  if (!v) return tl::unexpected(v.error());
  return v->value_or(fallback);
}

Parsed<AnimationQuery> ParseAnimationQuery(const HttpRequest& req) {
  AnimationQuery q;
  auto fps = QueryDouble(req, "fps", 1.0, 240.0);
  if (!fps) return Fail(ProblemFromStatus(fps.error()));
  q.timing.fps = fps->value_or(kDefaultFps);
  auto onset = QueryMs(req, "onset_ms", kDefaultOnsetMs, false, 10000.0);
  auto hold = QueryMs(req, "hold_ms", kDefaultHoldMs, true, 10000.0);
  auto offset = QueryMs(req, "offset_ms", kDefaultOffsetMs, false, 10000.0);
  auto asymmetry = QueryMs(req, "asymmetry_ms", kDefaultAsymmetryMs, true, kMaxAsymmetryMs);
  for (const auto* r : {&onset, &hold, &offset, &asymmetry}) {
    if (!*r) return Fail(ProblemFromStatus(r->error()));
  }
  q.timing.onset_s = *onset / 1000.0;
  q.timing.hold_s = *hold / 1000.0;
  q.timing.offset_s = *offset / 1000.0;
  q.asymmetry_ms = *asymmetry;
  // Both sides are at the apex together for hold - delay > hold - asymmetry seconds; at
  // least one frame interval of that makes a frame show the whole apex.
  const double frame_ms = 1000.0 / q.timing.fps;
  if (*hold < *asymmetry + frame_ms) {
    const std::string why = fmt::format(
        "must be at least asymmetry_ms + one frame ({} + {:.4g} ms), so that a frame shows "
        "both sides at the apex",
        *asymmetry, frame_ms);
    return Fail(ValidationProblem("invalid hold_ms", {{"query.hold_ms", why}}));
  }
  if (Status s = q.timing.Validate(); !s.ok()) {
    return Fail(ProblemFromStatus(s.WithFieldPrefix("query")));
  }
  return q;
}

// 422 when the answer would hold more than kMaxAnimationValues weights.
std::optional<HttpResponse> CheckAnswerSize(const HttpRequest& req, const AnimationQuery& q,
                                            const Rig& rig) {
  auto count = QueryInt(req, "count", 1, kMaxCount);
  if (!count) return ProblemFromStatus(count.error());
  const std::uint64_t frames = ClipFrameCount(q.timing, q.asymmetry_ms / 1000.0);
  const std::uint64_t values =
      static_cast<std::uint64_t>(count->value_or(1)) * frames * rig.blendshapes.size();
  if (values <= kMaxAnimationValues) return std::nullopt;
  const std::string why = fmt::format(
      "count × frames × blendshapes = {} × {} × {} = {} exceeds {}: lower count, fps or the "
      "durations",
      count->value_or(1), frames, rig.blendshapes.size(), values, kMaxAnimationValues);
  return ValidationProblem("animation too large", {{"query.count", why}});
}

// The answer's format: "json" (the default) or "gltf"; anything else is a 422.
Parsed<bool> WantsGltf(const HttpRequest& req) {
  const std::optional<std::string> format = req.Query("format");
  if (!format || *format == "json") return false;
  if (*format != "gltf") {
    return Fail(ValidationProblem("invalid format", {{"query.format", "must be json or gltf"}}));
  }
  return true;
}

// format=gltf on a replica: it has no store, so no rig assets; the call belongs to the
// primary (421 with its address, like every other refusal of a replica, and as
// docker/nginx.conf expects). Answered before the rig is looked up, so a replica does not
// fetch a rig from the primary only to refuse the call.
HttpResponse GltfOnReplica(const ServeConfig* config) {
  return ReplicaReadOnly("a replica holds no rig assets: send format=gltf to the primary",
                         config != nullptr ? config->replica_of : "");
}

// format=gltf (DESIGN §13 "glTF"): the GLB the rig was registered from, read before any
// work (`store` is a primary's). A rig registered as JSON has no asset to animate (409
// naming format); a rig registered from a GLB before assets were kept needs its GLB
// uploaded again (409).
using AssetOrNone = std::optional<storage::RigAsset>;
Parsed<AssetOrNone> RigAssetFor(const RegisteredRig& rig, storage::Store* store) {
  if (rig.format != "glb") {
    return Fail(Problem(409, "Conflict",
                        fmt::format("rig '{}' was registered as {}, not from a GLB: format=gltf "
                                    "needs the rig's own glTF asset; ask for format=json",
                                    rig.id, rig.format),
                        {{"query.format", "gltf needs a rig registered from a GLB"}}));
  }
  auto asset = store->GetRigAsset(rig.id);
  if (!asset) {
    // Deleted since the lookup: the call races a DELETE, and the rig is gone.
    if (asset.error().code() == StatusCode::kNotFound) return Fail(rig_api::RigNotFound(rig.id));
    return Fail(ProblemFromStatus(asset.error()));
  }
  if (!*asset) {
    return Fail(Problem(409, "Conflict",
                        fmt::format("rig '{}' was registered before its GLB was kept: upload the "
                                    "GLB again (POST /v1/rigs, the same id) to use format=gltf",
                                    rig.id),
                        {{"query.format", "the rig's GLB is not stored"}}));
  }
  return AssetOrNone(std::move(**asset));
}

// The rig's asset with one animation per clip on the mesh's morph weights.
HttpResponse GlbReply(const storage::RigAsset& asset, const Rig& rig,
                      std::span<const NamedClip> clips) {
  std::vector<std::string> targets;
  targets.reserve(rig.blendshapes.size());
  for (const Blendshape& b : rig.blendshapes) targets.push_back(b.name);
  const std::span<const std::uint8_t> bytes(reinterpret_cast<const std::uint8_t*>(asset.glb.data()),
                                            asset.glb.size());
  auto glb = AppendMorphAnimations(bytes, static_cast<int>(asset.mesh), targets, clips);
  if (!glb) {
    // The stored asset gave this rig, so any error here is the server's, not the client's.
    return ProblemFromStatus(
        Status::Internal("the rig's GLB could not be animated: " + glb.error().ToString()));
  }
  HttpResponse r;
  r.content_type = "model/gltf-binary";
  r.body.assign(reinterpret_cast<const char*>(glb->data()), glb->size());
  return r;
}

class AnimationRoutes {
 public:
  explicit AnimationRoutes(const ApiContext& c) : c_(c) {}

  HttpResponse Animations(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {"level",
                                    "count",
                                    "seed",
                                    "m",
                                    "r",
                                    "n",
                                    "t",
                                    "m_auto_by",
                                    "min_confidence",
                                    "region",
                                    "model_version",
                                    "fps",
                                    "onset_ms",
                                    "hold_ms",
                                    "offset_ms",
                                    "asymmetry_ms",
                                    "spread",
                                    "character",
                                    "style_radius",
                                    "format"});
        !s.ok()) {
      return ProblemFromStatus(s);
    }
    auto gltf = WantsGltf(req);
    if (!gltf) return gltf.error();
    if (*gltf && c_.store == nullptr) return GltfOnReplica(c_.config);
    auto rig = rig_api::LookupRig(*c_.rigs, req);
    if (!rig) return rig.error();
    const Rig& r = *(*rig)->rig;
    auto q = ParseAnimationQuery(req);
    if (!q) return q.error();
    if (auto too_large = CheckAnswerSize(req, *q, r)) return *too_large;
    AssetOrNone asset;
    if (*gltf) {
      auto found = RigAssetFor(**rig, c_.store);
      if (!found) return found.error();
      asset = std::move(*found);
    }
    auto generated = GenerateSmiles(req, c_);
    if (!generated) return generated.error();
    const SmilesResult& s = generated->result;
    std::vector<FeatureVector> targets;
    targets.reserve(s.points.size());
    for (const auto& p : s.points) targets.emplace_back(p[0], p[1], p[2]);
    auto solved =
        rig_api::SolveDefaultSmiles(**rig, rig_api::FeatureScale(generated->model.get()), targets);
    if (!solved) return solved.error();
    Rng delays = MakeRng(s.seed, kAnimationDelayStream);
    json clips = json::array();
    std::vector<NamedClip> gltf_clips;
    for (std::size_t i = 0; i < targets.size(); ++i) {
      const rig_api::SolvedPoint& p = (*solved)[i];
      const std::vector<std::string>& shapes = *p.shapes;
      std::vector<double> apex;
      json apex_json = json::object();
      for (const std::string& name : shapes) {
        apex.push_back(p.weights(FindBlendshape(r, name)));
        apex_json[name] = apex.back();
      }
      const ClipDelay delay = SampleClipDelay(q->asymmetry_ms / 1000.0, delays);
      auto clip = MakeClip(shapes, apex, q->timing, delay);
      if (!clip) return ProblemFromStatus(clip.error());
      if (asset) {
        gltf_clips.push_back({fmt::format("smile {} {}", s.label, i), std::move(*clip)});
        continue;
      }
      json one = {{"point", FeaturesToJson(targets[i].data())},
                  {"confidence", i < s.confidence.size() ? json(s.confidence[i]) : json(nullptr)},
                  {"residual", p.residual},
                  {"reachable", p.reachable},
                  {"apex", std::move(apex_json)}};
      one.update(ClipJson(*clip, delay));
      clips.push_back(std::move(one));
    }
    if (asset) return GlbReply(*asset, r, gltf_clips);
    json body = {{"model_version", generated->model->version()},
                 {"level", s.label},
                 {"seed", s.seed},
                 {"rig", (*rig)->id},
                 {"fps", q->timing.fps},
                 {"onset_ms", q->timing.onset_s * 1e3},
                 {"hold_ms", q->timing.hold_s * 1e3},
                 {"offset_ms", q->timing.offset_s * 1e3},
                 {"asymmetry_ms", q->asymmetry_ms},
                 {"params", ParamsJson(s.params, s.m_auto, generated->m_auto_by)},
                 {"acceptance_rate", s.acceptance_rate},
                 {"clips", std::move(clips)}};
    body.update(CalibrationJson(s));
    body.update(SpreadJson(*generated));
    body.update(CharacterJson(*generated));
    return JsonReply(200, body);
  }

 private:
  ApiContext c_;
};

}  // namespace

nlohmann::json ClipJson(const Clip& clip, const ClipDelay& delay) {
  json weights = json::object();
  for (std::size_t s = 0; s < clip.shapes.size(); ++s) weights[clip.shapes[s]] = clip.curves[s];
  return {{"delay", {{"side", std::string(FaceSideName(delay.side))}, {"ms", delay.seconds * 1e3}}},
          {"times", clip.times},
          {"weights", std::move(weights)}};
}

void RegisterAnimationRoutes(HttpServer& server, const ApiContext& context) {
  auto self = std::make_shared<AnimationRoutes>(context);
  server.Route("GET", "/v1/rigs/([^/]+)/animations",
               RouteOptions{Role::kClient, 0, "/v1/rigs/{id}/animations"},
               [self](const HttpRequest& r) { return self->Animations(r); });
}

}  // namespace smiled::server
