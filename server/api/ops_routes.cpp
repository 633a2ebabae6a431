// Operations: GET /healthz (liveness), /readyz (database answers and a model is
// published; "degraded" while the last training failed or found no significant k, so the
// served model is older than the data), /metrics (Prometheus), /v1/openapi.json (the embedded
// contract).
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "server/api/api.h"
#include "server/api/api_util.h"
#include "server/embedded_assets.h"
#include "server/trainer/trainer_json.h"

namespace smiled::server {

using nlohmann::json;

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
    if (model) {
      checks["model"] = "serving version " + std::to_string(model->version());
      if (degraded) checks["training"] = *degraded;
    } else {
      const TrainingStatus s = c.trainer->status();
      std::string why = "no model published";
      if (s.last_attempt && !s.last_attempt->reason.empty()) {
        why += ": " + s.last_attempt->reason;
      }
      checks["model"] = why;
      ready = false;
    }
    if (ready && degraded) {
      return JsonReply(200, {{"status", "degraded"},
                             {"reason", *degraded},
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
