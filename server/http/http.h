// server/http/http.h — smiled's own HTTP types. Handlers see only these; cpp-httplib is
// confined to http_server.cpp (STYLE: thin transport layer, as llama.cpp's server-http.h).
//
// A handler parses the request, calls a service and serialises the answer. It must not
// throw; if it does, the edge answers a problem+json 500 without internals.
//
// Thread-safety: HttpServer::Handle/Route must be called before Listen(); handlers run
// concurrently on the worker pool and must be thread-safe themselves.
#ifndef SMILED_SERVER_HTTP_HTTP_H_
#define SMILED_SERVER_HTTP_HTTP_H_

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "smiled/status.h"

namespace smiled::server {

// Roles of bearer tokens (DESIGN §6). kNone: the route is public.
enum class Role { kNone, kClient, kIngest, kAdmin };
std::string_view RoleName(Role role);
// "admin" | "ingest" | "client" -> the role; anything else -> nullopt.
std::optional<Role> ParseRole(std::string_view name);
// Whether a token with role `granted` may call a route that requires `required`:
// kNone is public, admin satisfies everything, ingest and client only themselves.
bool RoleSatisfies(Role granted, Role required);

// ASCII case-insensitive equality (header names, media types, auth schemes).
bool EqualsIgnoreCase(std::string_view a, std::string_view b);

struct HttpRequest {
  std::string method;  // "GET", "POST", ...
  std::string path;    // decoded path, no query
  std::multimap<std::string, std::string> query;
  std::string query_text;  // the raw query after '?', undecoded (CheckQuery counts repeats)
  // Header names are stored lower-case.
  std::multimap<std::string, std::string> headers;
  std::string body;
  std::vector<std::string> path_params;  // regex captures of the route pattern, in order
  std::string remote_addr;               // the socket peer (never a client-sent header)
  std::string request_id;                // X-Request-Id (echoed if valid, else generated)
  Role role = Role::kNone;               // the role the bearer token granted

  // The first query value named `name`, if any.
  std::optional<std::string> Query(std::string_view name) const;
  // The first header named `name` (case-insensitive), if any.
  std::optional<std::string> Header(std::string_view name) const;
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;  // extra headers

  static HttpResponse Json(int status, std::string body);
  static HttpResponse Text(int status, std::string content_type, std::string body);
  // Adds an extra header (Content-Type, Content-Length and X-Request-Id are set by the
  // edge and must not be added here); returns *this for chaining.
  HttpResponse& WithHeader(std::string name, std::string value);
};

// True when the request's If-None-Match lists `etag` or is "*" (weak comparison, RFC 9110
// 13.1.2: W/"x" matches "x"). A handler answers 304 then.
bool MatchesIfNoneMatch(const HttpRequest& request, std::string_view etag);

using Handler = std::function<HttpResponse(const HttpRequest&)>;

struct RouteOptions {
  // The least role that may call the route (admin > ingest, admin > client).
  Role role = Role::kNone;
  // Largest accepted request body; 0 = the route takes no body (a body is then a 413
  // unless it is empty).
  std::size_t max_body_bytes = 0;
  // Name used in metrics and logs; defaults to the pattern.
  std::string metric_name;
};

// Convenience constructors for RouteOptions, e.g.
//   server.Route("POST", "/v1/responses", BodyRoute(Role::kIngest, 1 << 20), handler);
inline RouteOptions PublicRoute(std::string metric_name = {}) {
  return RouteOptions{Role::kNone, 0, std::move(metric_name)};
}
inline RouteOptions RoleRoute(Role role, std::string metric_name = {}) {
  return RouteOptions{role, 0, std::move(metric_name)};
}
inline RouteOptions BodyRoute(Role role, std::size_t max_body_bytes, std::string metric_name = {}) {
  return RouteOptions{role, max_body_bytes, std::move(metric_name)};
}

}  // namespace smiled::server

#endif  // SMILED_SERVER_HTTP_HTTP_H_
