#include "server/replica/replica_routes.h"

#include <charconv>
#include <memory>
#include <set>
#include <utility>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "server/api/api_util.h"
#include "server/api/replication.h"
#include "server/model/model_json.h"

namespace smiled::server {
namespace {

using nlohmann::json;

json StatusJson(const ReplicaStatus& s) {
  return {{"primary", s.primary},
          {"state", s.state},
          {"serving_version", s.serving_version},
          {"primary_version", s.primary_version},
          {"last_sync_at", s.last_sync_at.empty() ? json(nullptr) : json(s.last_sync_at)},
          {"last_error", s.last_error.empty() ? json(nullptr) : json(s.last_error)},
          {"consecutive_failures", s.consecutive_failures},
          {"lineage", s.lineage.empty() ? json(nullptr) : json(s.lineage)},
          {"rig_set", s.rig_set.empty() ? json(nullptr) : json(s.rig_set)},
          {"resyncs", s.resyncs},
          {"last_resync", s.last_resync_at.empty()
                              ? json(nullptr)
                              : json{{"at", s.last_resync_at}, {"reason", s.last_resync_reason}}}};
}

// `r` (a problem) with extra members merged into its body.
HttpResponse WithMembers(HttpResponse r, const json& members) {
  json body = json::parse(r.body, nullptr, /*allow_exceptions=*/false);
  if (body.is_object()) {
    body.update(members);
    r.body = body.dump();
  }
  return r;
}

// "/v1/rigs/{id}/solve" → "/v1/rigs/([^/]+)/solve"; a trailing placeholder takes the rest
// of the path (as the web routes' "/survey/{asset}" does); '.' is literal.
std::string TemplateRegex(const std::string& path_template) {
  std::string out;
  for (std::size_t i = 0; i < path_template.size(); ++i) {
    const char ch = path_template[i];
    if (ch == '{') {
      const std::size_t close = path_template.find('}', i);
      if (close == std::string::npos) break;
      out += close + 1 == path_template.size() ? "(.+)" : "([^/]+)";
      i = close;
    } else if (ch == '.' || ch == '\\' || ch == '(' || ch == ')' || ch == '[' || ch == ']' ||
               ch == '*' || ch == '+' || ch == '?' || ch == '^' || ch == '$' || ch == '|') {
      out += '\\';
      out += ch;
    } else {
      out += ch;
    }
  }
  return out;
}

HttpResponse Ready(const ReplicaRoutesContext& c) {
  const ReplicaStatus st = c.replica->status();
  json checks = json::object();
  checks["database"] = "none: a replica serves its primary's snapshots";
  if (!st.last_error.empty()) {
    checks["primary"] = "cannot sync: " + st.last_error;
  } else {
    checks["primary"] = st.last_sync_at.empty() ? "not checked yet" : "in sync";
  }
  if (st.resyncs > 0) {
    checks["lineage"] = fmt::format("{} at {}", st.last_resync_reason, st.last_resync_at);
  } else {
    checks["lineage"] = st.lineage.empty() ? "not known yet" : "following " + st.lineage;
  }
  const auto model = c.models->Current();
  if (model) {
    checks["model"] = fmt::format("serving version {}{}", model->version(),
                                  st.state == "stale" ? " (the last good model: stale)" : "");
    return JsonReply(200, {{"status", "ready"},
                           {"model_version", model->version()},
                           {"checks", std::move(checks)},
                           {"replica", StatusJson(st)}});
  }
  checks["model"] = "no snapshot from the primary yet";
  HttpResponse r = Problem(503, "Not ready",
                           "no model snapshot from the primary " + st.primary + " yet" +
                               (st.last_error.empty() ? "" : ": " + st.last_error),
                           {}, "urn:smiled:problem:not-ready");
  r.headers.emplace_back("Retry-After", "5");
  return WithMembers(std::move(r), {{"checks", std::move(checks)}, {"replica", StatusJson(st)}});
}

HttpResponse Snapshot(const ReplicaRoutesContext& c, const HttpRequest& req) {
  if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
  const std::string& text = req.path_params.at(0);
  auto parsed = ParseModelVersion(text, "path.v");
  if (!parsed) return ValidationProblem("invalid version", {{"path.v", parsed.error().message()}});
  const std::int64_t v = *parsed;
  auto model = c.models->Version(v);
  if (!model) {
    if (model.error().code() == StatusCode::kNotFound) {
      return Problem(404, "Not Found", fmt::format("no model version {}", v));
    }
    return ProblemFromStatus(Status::Unavailable(
        fmt::format("version {} is not held here and the primary cannot be reached", v)));
  }
  // The primary's ETag (version + fingerprint + lineage): one resource, whichever instance
  // answers (a resync drops every version of another lineage, so they all are of this one).
  const std::string lineage = c.replica->lineage();
  const std::string etag = SnapshotEtag((*model)->version(), (*model)->fingerprint(), lineage);
  HttpResponse r = MatchesIfNoneMatch(req, etag) ? HttpResponse::Text(304, "application/json", "")
                                                 : HttpResponse::Json(200, (*model)->json());
  r.headers.emplace_back("ETag", etag);
  r.headers.emplace_back(kLineageHeader, lineage);
  if (r.status == 200) {
    r.headers.emplace_back("Cache-Control", "public, max-age=31536000, immutable");
  }
  return r;
}

}  // namespace

bool ServedByReplica(const std::string& method, const std::string& path_template) {
  static const std::set<std::pair<std::string, std::string>> kServed = {
      {"GET", "/healthz"},
      {"GET", "/readyz"},
      {"GET", "/metrics"},
      {"GET", "/v1/openapi.json"},
      {"GET", "/v1/model"},
      {"GET", "/v1/model/versions/{v}"},
      {"GET", "/v1/model/tradeoff"},
      {"GET", "/v1/smiles"},
      {"POST", "/v1/solve"},
      {"GET", "/v1/render.svg"},
      {"GET", "/v1/predict"},
      {"POST", "/v1/predict"},
      {"GET", "/v1/model/calibration"},
      // Rig reads and generation (DESIGN §14): the rig is fetched from the primary once.
      {"GET", "/v1/rigs/{id}"},
      {"GET", "/v1/rigs/{id}/smiles"},
      {"GET", "/v1/rigs/{id}/animations"},
      {"POST", "/v1/rigs/{id}/solve"},
  };
  return kServed.count({method, path_template}) > 0;
}

void RegisterReplicaRoutes(HttpServer& server, const ReplicaRoutesContext& context,
                           const std::vector<RouteInfo>& primary_routes) {
  const ReplicaRoutesContext c = context;
  server.Route("GET", "/readyz", PublicRoute("/readyz"),
               [c](const HttpRequest&) { return Ready(c); });
  server.Route("GET", "/v1/model/versions/([^/]+)", PublicRoute("/v1/model/versions/{v}"),
               [c](const HttpRequest& req) { return Snapshot(c, req); });
  for (const RouteInfo& route : primary_routes) {
    if (ServedByReplica(route.method, route.path_template)) continue;
    // The refusal takes a body where the primary's route does (RouteInfo does not say, so
    // the primary's one body-less POST is named here), so it answers 421, not 411/413.
    const bool body = (route.method == "POST" || route.method == "PUT") &&
                      route.path_template != "/v1/model/retrain";
    const std::string detail = fmt::format(
        "this instance is a read-only replica of {}; {} {} needs the primary's database: send "
        "it to the primary",
        c.replica->primary(), route.method, route.path_template);
    server.Route(route.method, TemplateRegex(route.path_template),
                 RouteOptions{route.role, body ? c.max_body_bytes : 0, route.path_template},
                 [detail, primary = c.replica->primary()](const HttpRequest&) {
                   return ReplicaReadOnly(detail, primary);
                 });
  }
}

}  // namespace smiled::server
