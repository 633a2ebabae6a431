// Operations: GET /healthz (liveness), /readyz (database answers and a model is
// published; "degraded" while the last training failed or found no significant k, so the
// served model is older than the data, or while a level of the served model cannot
// generate), /metrics (Prometheus), /v1/openapi.json (the embedded contract).
//
// A level that cannot generate (issue 19): its PVL region at the model's defaults is empty
// (the cover proves it), so GET /v1/smiles?level= without overrides answers 422 for it.
// /readyz stays 200 with status "degraded", names the levels in "reason" and
// checks.levels: the other levels serve, and every instance (primary and replicas, DESIGN
// §10) serves the same model snapshot, so taking one out of a load balancer's rotation would
// only lose capacity. 503 stays reserved for "cannot serve at all" (no database, no model).
#include <optional>
#include <string>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "server/api/api.h"
#include "server/api/api_util.h"
#include "server/embedded_assets.h"
#include "server/trainer/trainer_json.h"

namespace smiled::server {

using nlohmann::json;

namespace {

// Fills checks["levels"] (label → "ok" or why not) and returns the reason when some level
// of `model` cannot generate at its defaults; nullopt when every level can.
std::optional<std::string> UngenerableLevels(const Model& model, json* checks) {
  json levels = json::object();
  std::string names;
  for (int level = 0; level < static_cast<int>(model.labels().size()); ++level) {
    const std::string& label = model.labels()[static_cast<std::size_t>(level)];
    auto empty = model.PvlRegionEmpty(level, {});
    if (empty && !*empty) {
      levels[label] = "ok";
      continue;
    }
    levels[label] = empty ? "empty positive region at the defaults" : empty.error().message();
    names += (names.empty() ? "" : ", ") + label;
  }
  (*checks)["levels"] = std::move(levels);
  if (names.empty()) return std::nullopt;
  const PvlParams p = model.default_params();
  return fmt::format(
      "level{} {} of version {} cannot generate: the positive region is empty at the defaults "
      "(m={}, r={}, n={}, t={}); GET /v1/smiles answers 422 there unless m, r, n or t is given",
      names.find(',') == std::string::npos ? "" : "s", names, model.version(), p.m, p.r, p.n, p.t);
}

}  // namespace

void RegisterOpsRoutes(HttpServer& server, const ApiContext& c) {
  server.Route("GET", "/healthz", RouteOptions{Role::kNone, 0, "/healthz"}, [](const HttpRequest&) {
    return JsonReply(200, {{"status", "ok"}});
  });

  server.Route("GET", "/readyz", RouteOptions{Role::kNone, 0, "/readyz"}, [c](const HttpRequest&) {
    json checks = json::object();
    bool ready = true;
    auto counts = c.store->GetCounts();
    checks["database"] = counts ? "ok" : counts.error().message();
    ready = ready && counts.has_value();
    const auto model = c.models->Current();
    const std::optional<std::string> degraded = c.trainer->degraded();
    std::optional<std::string> why_degraded = degraded;
    if (model) {
      checks["model"] = "serving version " + std::to_string(model->version());
      if (degraded) checks["training"] = *degraded;
      if (auto levels = UngenerableLevels(*model, &checks)) {
        why_degraded = why_degraded ? *why_degraded + "; " + *levels : *levels;
      }
    } else {
      const TrainingStatus s = c.trainer->status();
      std::string why = "no model published";
      if (s.last_attempt && !s.last_attempt->reason.empty()) {
        why += ": " + s.last_attempt->reason;
      }
      checks["model"] = why;
      ready = false;
    }
    if (ready && why_degraded) {
      return JsonReply(200, {{"status", "degraded"},
                             {"reason", *why_degraded},
                             {"model_version", model->version()},
                             {"checks", checks}});
    }
    if (ready) {
      return JsonReply(
          200, {{"status", "ready"}, {"model_version", model->version()}, {"checks", checks}});
    }
    HttpResponse r =
        Problem(503, "Not ready", "the service is not ready", {}, "urn:smiled:problem:not-ready");
    json body = json::parse(r.body, nullptr, false);
    if (body.is_object()) {
      body["checks"] = checks;
      r.body = body.dump();
    }
    r.headers.emplace_back("Retry-After", "5");
    return r;
  });

  server.ServeMetrics("/metrics");

  server.Route("GET", "/v1/openapi.json", RouteOptions{Role::kNone, 0, "/v1/openapi.json"},
               [](const HttpRequest& req) {
                 if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
                 auto doc = FindEmbeddedAsset("openapi.json");
                 if (!doc) return Problem(404, "Not Found", "no OpenAPI document was built in");
                 HttpResponse r = HttpResponse::Json(200, std::string(*doc));
                 r.headers.emplace_back("Cache-Control", "public, max-age=3600");
                 return r;
               });
}

}  // namespace smiled::server
