// The rig registry routes (DESIGN §5, §6; proto/openapi.json): POST/GET /v1/rigs and
// GET/DELETE /v1/rigs/{id}. The solve routes live in solve_routes.cpp, the request parsing
// in rig_request.cpp, the solving in rig_solve.cpp.
//
// An upload is a compact JSON rig (read by core under the contract's CompactRig options) or
// a GLB plus landmark parameters; either way the rig cache stores its compact JSON under a
// content-addressed id, and a second upload of the same content finds the first (200, not
// 201), atomically even while DELETEs of it race the upload.
#include <algorithm>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "server/api/animation_routes.h"
#include "server/api/api.h"
#include "server/api/api_util.h"
#include "server/api/rig_request.h"
#include "server/api/rig_solve.h"
#include "server/rigs/rig_cache.h"
#include "smiled/rig_io.h"

namespace smiled::server {
namespace {

using nlohmann::json;
using namespace rig_api;  // NOLINT(google-build-using-namespace): this file's own helpers

class RigRoutes {
 public:
  explicit RigRoutes(const ApiContext& c) : c_(c) {}

  HttpResponse Create(const HttpRequest& req) const {
    const std::string media = MediaType(req);
    if (media == "model/gltf-binary") return CreateFromGlb(req);
    if (!IsJsonMedia(media)) {
      return Problem(415, "Unsupported Media Type",
                     "the body must be application/json (a compact rig) or model/gltf-binary "
                     "(Content-Type was '" +
                         req.Header("content-type").value_or("") + "')",
                     {{"header.content-type", "must be application/json or model/gltf-binary"}});
    }
    if (!req.query.empty()) {
      const std::string name = req.query.begin()->first;
      return ValidationProblem(
          "query parameters apply to model/gltf-binary uploads only",
          {{"query." + name, "is not a parameter of a compact JSON (application/json) upload"}});
    }
    auto body = ParseJsonObject(req);
    if (!body) return body.error();
    auto rig = ParseRigObject(*body, "", "rig");
    if (!rig) return rig.error();
    return Register(*rig, "json");
  }

  HttpResponse List(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    auto rigs = c_.rigs->List();
    if (!rigs) return ProblemFromStatus(rigs.error());
    json list = json::array();
    for (const auto& r : *rigs) {
      list.push_back({{"id", r->id},
                      {"name", r->name},
                      {"format", r->format},
                      {"created_at", r->created_at},
                      {"blendshape_count", r->rig->blendshapes.size()}});
    }
    return JsonReply(200, {{"rigs", std::move(list)}});
  }

  HttpResponse Get(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {"include"}); !s.ok()) return ProblemFromStatus(s);
    if (const auto include = req.Query("include")) {
      if (*include != "content") {
        return ValidationProblem("invalid include", {{"query.include", "must be 'content'"}});
      }
      return GetContent(req);
    }
    auto rig = LookupRig(*c_.rigs, req);
    if (!rig) return rig.error();
    return JsonReply(200, RigJson(**rig));
  }

  // ?include=content (DESIGN §14): the Rig plus "content", the stored compact JSON exactly
  // as its id was hashed from, for replicas to fetch and check. The content is the rig
  // owner's asset: an admin token only (replicas use one).
  HttpResponse GetContent(const HttpRequest& req) const {
    if (req.role != Role::kAdmin) {
      return Problem(403, "Forbidden", "include=content needs an admin token (the replicas')",
                     {{"query.include", "needs an admin token"}});
    }
    if (c_.store == nullptr) {
      return ReplicaReadOnly("a replica holds no stored rigs: ask the primary for include=content",
                             c_.config != nullptr ? c_.config->replica_of : "");
    }
    const std::string& id = req.path_params.at(0);
    if (!ValidRigId(id)) return RigNotFound(id);
    auto record = c_.store->GetRig(id);
    if (!record) {
      if (record.error().code() == StatusCode::kNotFound) return RigNotFound(id);
      return ProblemFromStatus(record.error());
    }
    auto rig = LookupRig(*c_.rigs, req);
    if (!rig) return rig.error();
    json body = RigJson(**rig);
    body["content"] = record->data;
    HttpResponse r = JsonReply(200, body);
    r.headers.emplace_back("Cache-Control", "private, no-store");
    return r;
  }

  HttpResponse Delete(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    const std::string& id = req.path_params.at(0);
    if (!ValidRigId(id)) return RigNotFound(id);
    if (Status s = c_.rigs->Delete(id); !s.ok()) {
      if (s.code() == StatusCode::kNotFound) return RigNotFound(id);
      return ProblemFromStatus(s);
    }
    HttpResponse r;
    r.status = 204;
    r.content_type.clear();
    return r;
  }

 private:
  // `glb`: the uploaded GLB, kept with the rig for format=gltf animations (its first upload
  // wins; a rig registered before assets were kept gets one when uploaded again).
  HttpResponse Register(const Rig& rig, std::string_view format,
                        const storage::RigAsset* glb = nullptr) const {
    auto registered = c_.rigs->Register(rig, format, glb);
    if (!registered) {
      const Status& s = registered.error();
      if (s.code() == StatusCode::kInvalidArgument) {
        return ValidationProblem("invalid rig: " + s.message(), {{s.field(), s.message()}});
      }
      return ProblemFromStatus(s);
    }
    HttpResponse r = JsonReply(registered->created ? 201 : 200, RigJson(*registered->rig));
    if (registered->created) r.headers.emplace_back("Location", "/v1/rigs/" + registered->rig->id);
    return r;
  }

  // A core load error as the upload's 422 (landmark fields become query parameters).
  static HttpResponse GlbProblem(const Status& s) {
    if (s.code() == StatusCode::kInternal) return ProblemFromStatus(s);
    std::string field = s.field();
    if (field.starts_with("landmarks.")) field = "query." + field.substr(10);
    if (field == "mesh") field = "query.mesh";
    const char* what = s.code() == StatusCode::kDataLoss        ? "truncated or corrupt glTF"
                       : s.code() == StatusCode::kUnimplemented ? "unsupported glTF"
                                                                : "invalid glTF rig";
    return ValidationProblem(fmt::format("{}: {}", what, s.message()), {{field, s.message()}});
  }

  HttpResponse CreateFromGlb(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {"name", "mesh", "upper_lip", "lower_lip", "mouth_corner_left",
                                    "mouth_corner_right", "pupil_left", "pupil_right", "up"});
        !s.ok()) {
      return ProblemFromStatus(s);
    }
    Errors errors;
    GlbUploadQuery upload = ParseGlbUploadQuery(req, &errors);
    if (!errors.empty()) return errors.Reply("upload");
    ApplyGlbDefaults(req.body, &upload);
    const std::span<const std::uint8_t> bytes(
        reinterpret_cast<const std::uint8_t*>(req.body.data()), req.body.size());
    Result<Rig> rig = LoadGltfRig(bytes, upload.spec);
    if (!rig) return GlbProblem(rig.error());
    if (rig->blendshapes.empty()) {
      return ValidationProblem(fmt::format("mesh {} has no morph targets", upload.spec.mesh),
                               {{"query.mesh", "the mesh has no morph targets (blendshapes)"}});
    }
    if (upload.up) rig->up = *upload.up;
    rig->name = upload.spec.name;
    const storage::RigAsset glb{"", upload.spec.mesh, req.body};
    return Register(*rig, "glb", &glb);
  }

  ApiContext c_;
};

}  // namespace

void RegisterRigRoutes(HttpServer& server, const ApiContext& context) {
  const std::size_t upload = context.config != nullptr && context.config->max_body_bytes > 0
                                 ? static_cast<std::size_t>(context.config->max_body_bytes)
                                 : std::size_t{8} << 20;
  auto self = std::make_shared<RigRoutes>(context);
  auto route = [&](const char* method, const char* pattern, const char* name, Role role,
                   std::size_t body, HttpResponse (RigRoutes::*fn)(const HttpRequest&) const) {
    server.Route(method, pattern, RouteOptions{role, body, name},
                 [self, fn](const HttpRequest& r) { return ((*self).*fn)(r); });
  };
  route("POST", "/v1/rigs", "/v1/rigs", Role::kAdmin, upload, &RigRoutes::Create);
  route("GET", "/v1/rigs", "/v1/rigs", Role::kClient, 0, &RigRoutes::List);
  route("GET", "/v1/rigs/([^/]+)", "/v1/rigs/{id}", Role::kClient, 0, &RigRoutes::Get);
  route("DELETE", "/v1/rigs/([^/]+)", "/v1/rigs/{id}", Role::kAdmin, 0, &RigRoutes::Delete);
  rig_api::RegisterSolveRoutes(server, context, upload);
  RegisterAnimationRoutes(server, context);
}

}  // namespace smiled::server
