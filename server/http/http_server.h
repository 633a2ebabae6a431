// server/http/http_server.h — the HTTP edge: routing, limits, auth, request ids, access
// log and metrics around cpp-httplib 0.11.4 (DESIGN §9), behind smiled's own types.
//
// What the edge guarantees to route handlers, before a handler runs:
//  - the route matched (else 404; 405 with Allow when the path exists for other methods;
//    OPTIONS answers 204 with Allow); the path is decoded, has no control characters,
//    no "." / ".." segments, is valid UTF-8 and at most max_path_bytes (else 400 / 414);
//  - an HTTP/1.1 request has exactly one Host header field, HTTP/1.0 at most one (else
//    400, RFC 9112 §3.2);
//  - the bearer token grants the route's role (else 401 with WWW-Authenticate, or 403);
//  - request framing is safe: no Transfer-Encoding (chunked → 411 on body routes, 413 on
//    routes without a body), no Content-Encoding (415), a single numeric Content-Length
//    (else 400), Content-Length present on body routes (411) and within the route's cap
//    (413, decided from the header: the body is never read), no body on routes that take
//    none (413). These checks run before the body is read;
//  - the body is fully read (at most the cap) into HttpRequest::body.
// And on every response: X-Request-Id (a valid client value echoed, else 32 random hex
// digits), problem+json for every error the edge or the library produces, no internals
// (a throwing handler becomes a generic 500), an access-log line and request metrics
// whose labels are bounded (unknown methods count as "other"; see access_log.h).
// The rules themselves are a pure function in admission.h; the transport is in
// edge_transport.h and the one reach into httplib's internals in httplib_override.h.
//
// Capacity: `threads` workers; accepted connections wait in a queue of `max_queued`;
// beyond that a connection is answered 503 + Retry-After at once (a canned response
// written by the accept thread, then a lingering close). Idle keep-alive connections
// are closed when others are waiting. Request line + headers must arrive within
// `read_timeout` in total (slowloris) and be at most `max_header_bytes`.
//
// Thread-safety: configure (Route, SetTokens) before Listen(); Stop() may be called from
// any thread (e.g. a signal watcher), also before Listen() starts, and makes Listen()
// return after in-flight requests finish.
#ifndef SMILED_SERVER_HTTP_HTTP_SERVER_H_
#define SMILED_SERVER_HTTP_HTTP_SERVER_H_

#include <chrono>
#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "server/http/http.h"
#include "smiled/status.h"

namespace smiled::server {

class Metrics;
class TokenStore;

struct HttpServerOptions {
  // Worker threads (cpp-httplib's pool is replaced through new_task_queue).
  std::size_t threads = 8;
  // Requests waiting for a worker beyond this are answered 503 with Retry-After.
  std::size_t max_queued = 256;
  // Keep-alive: requests per connection and idle timeout.
  std::size_t keep_alive_max_count = 100;
  std::chrono::seconds keep_alive_timeout{5};
  // Socket read/write timeouts (slow clients cannot hold a worker for longer).
  std::chrono::seconds read_timeout{10};
  std::chrono::seconds write_timeout{10};
  // Largest body any route accepts (a route's own max_body_bytes may be smaller).
  std::size_t max_body_bytes = 8 << 20;

  // --- added by the edge implementation ---
  // Finer-grained timeouts; when non-zero they override the second-based fields above
  // (tests use sub-second values).
  std::chrono::milliseconds keep_alive_timeout_ms{0};
  std::chrono::milliseconds read_timeout_ms{0};
  std::chrono::milliseconds write_timeout_ms{0};
  // Request line + all headers, in bytes (431 beyond). cpp-httplib itself allows any
  // number of header lines of up to 8192 bytes each.
  std::size_t max_header_bytes = 64 << 10;
  // Header fields per request (431 beyond).
  std::size_t max_header_count = 100;
  // Decoded path length (414 beyond; cpp-httplib answers 414 above 8192 raw bytes).
  std::size_t max_path_bytes = 2048;
  // Retry-After on 503 "queue full" answers.
  std::chrono::seconds retry_after{1};
  // How often the accept loop wakes up to notice Stop() (httplib's idle interval).
  std::chrono::milliseconds idle_interval{100};
  // A rejected connection with unread input is drained this long before close, so the
  // client reads the answer instead of a TCP reset.
  std::chrono::milliseconds linger{1000};
  // Pending-connection backlog of the listening socket (cpp-httplib compiles in 5).
  int listen_backlog = 511;
  // One access-log line per request (info level on the "access" logger).
  bool access_log = true;

  // Checks the values (threads >= 1, keep_alive_max_count >= 1, ...).
  Status Validate() const;
};

// A registered route, as `smiled routes` prints it.
struct RouteInfo {
  std::string method;
  std::string path_template;  // RouteOptions::metric_name: the OpenAPI path template
  Role role = Role::kNone;
};

class HttpServer {
 public:
  // `metrics` may be null (the server then keeps a private registry).
  HttpServer(HttpServerOptions options, std::shared_ptr<Metrics> metrics);
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  // Registers `handler` for `method` and a path `pattern` (ECMAScript regex matched
  // against the whole path; capture groups become HttpRequest::path_params).
  // A GET route also answers HEAD. Routes are tried in registration order.
  // An invalid regex is a programmer error: it is logged and the route is not added.
  void Route(const std::string& method, const std::string& pattern, RouteOptions options,
             Handler handler);

  // Every registered route, in registration order.
  std::vector<RouteInfo> Routes() const;

  // GET `path` → the Prometheus text of metrics() (public unless `role` says otherwise).
  void ServeMetrics(const std::string& path = "/metrics", Role role = Role::kNone);

  // Bearer tokens (see auth.h). None configured = open mode, allowed only on loopback.
  void SetTokens(std::shared_ptr<const TokenStore> tokens);

  // Binds host:port (port 0 = ephemeral). Errors name the address (port taken, ...).
  // Refuses (FailedPrecondition) a non-loopback host when no tokens are configured; on
  // loopback without tokens it logs that the server runs open.
  Status Bind(const std::string& host, int port);
  // The bound port (after Bind).
  int port() const;
  // Serves until Stop(); returns after in-flight requests have finished.
  Status Listen();
  void Stop();

  // The registry the edge records into (the one passed in, or its own).
  const std::shared_ptr<Metrics>& metrics() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace smiled::server

#endif  // SMILED_SERVER_HTTP_HTTP_SERVER_H_
