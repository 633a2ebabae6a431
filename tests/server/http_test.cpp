// tests/server/http_test.cpp — the HTTP edge against an in-process server on an ephemeral
// port: routing, problem+json errors, request ids, hostile framing, limits, capacity,
// slow clients and graceful stop (issue 8, DESIGN §9).
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <future>
#include <memory>
#include <string>
#include <thread>

#include <httplib.h>
#include <spdlog/spdlog.h>
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "server/http/http.h"
#include "server/http/http_server.h"
#include "server/http/problem.h"
#include "server/http/signals.h"
#include "server/metrics/metrics.h"

namespace {

using smiled::server::BodyRoute;
using smiled::server::HttpRequest;
using smiled::server::HttpResponse;
using smiled::server::HttpServer;
using smiled::server::HttpServerOptions;
using smiled::server::PublicRoute;
using smiled::server::Role;
using namespace std::chrono_literals;

HttpServerOptions FastOptions() {
  HttpServerOptions o;
  o.threads = 4;
  o.max_queued = 16;
  o.keep_alive_timeout_ms = 500ms;
  o.read_timeout_ms = 1000ms;
  o.write_timeout_ms = 1000ms;
  o.idle_interval = 20ms;
  o.linger = 200ms;
  o.access_log = false;
  return o;
}

// A server serving on a background thread; stopped and joined on destruction.
class Running {
 public:
  explicit Running(std::unique_ptr<HttpServer> server) : server_(std::move(server)) {
    const smiled::Status s = server_->Bind("127.0.0.1", 0);
    REQUIRE(s.ok());
    thread_ = std::thread([this] { status_ = server_->Listen(); });
  }
  ~Running() { StopAndJoin(); }
  void StopAndJoin() {
    server_->Stop();
    if (thread_.joinable()) thread_.join();
  }
  int port() const { return server_->port(); }
  HttpServer& server() { return *server_; }
  httplib::Client Client() const {
    httplib::Client c("127.0.0.1", port());
    c.set_connection_timeout(2, 0);
    c.set_read_timeout(5, 0);
    return c;
  }
  const smiled::Status& status() const { return status_; }

 private:
  std::unique_ptr<HttpServer> server_;
  std::thread thread_;
  smiled::Status status_;
};

// The routes most tests use.
std::unique_ptr<HttpServer> MakeServer(HttpServerOptions o = FastOptions()) {
  spdlog::set_level(spdlog::level::warn);
  auto s = std::make_unique<HttpServer>(o, std::make_shared<smiled::server::Metrics>());
  s->Route("GET", "/v1/faces/([^/]+)", PublicRoute("/v1/faces/{id}"), [](const HttpRequest& r) {
    nlohmann::json j = {{"id", r.path_params.at(0)},
                        {"q", r.Query("q").value_or("")},
                        {"remote", r.remote_addr},
                        {"request_id", r.request_id}};
    return HttpResponse::Json(200, j.dump());
  });
  s->Route("PUT", "/v1/faces/([^/]+)", BodyRoute(Role::kNone, 1024), [](const HttpRequest& r) {
    return HttpResponse::Json(200, nlohmann::json{{"bytes", r.body.size()}}.dump());
  });
  s->Route("POST", "/echo", BodyRoute(Role::kNone, 1024),
           [](const HttpRequest& r) { return HttpResponse::Text(200, "text/plain", r.body); });
  s->Route("POST", "/nobody", PublicRoute(),
           [](const HttpRequest&) { return HttpResponse::Json(200, R"({"ok":true})"); });
  s->Route("GET", "/fast", PublicRoute(),
           [](const HttpRequest&) { return HttpResponse::Json(200, R"({"ok":true})"); });
  s->Route("GET", "/throw", PublicRoute(), [](const HttpRequest&) -> HttpResponse {
    throw std::runtime_error("secret internal detail /etc/shadow");
  });
  s->Route("GET", "/throw-int", PublicRoute(),
           [](const HttpRequest&) -> HttpResponse { throw 42; });
  s->ServeMetrics();
  return s;
}

bool IsProblem(const httplib::Result& res, int status) {
  if (!res || res->status != status) return false;
  if (res->get_header_value("Content-Type") != "application/problem+json") return false;
  auto j = nlohmann::json::parse(res->body, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return false;
  return j.size() == 5 && j.contains("type") && j.contains("title") && j["status"] == status &&
         j.contains("detail") && j["errors"].is_array();
}

// --- raw sockets for protocol abuse --------------------------------------------------
int Connect(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  REQUIRE(fd >= 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  REQUIRE(::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0);
  return fd;
}

bool SendAll(int fd, const std::string& s) {
  std::size_t off = 0;
  while (off < s.size()) {
    const ssize_t n = ::send(fd, s.data() + off, s.size() - off, MSG_NOSIGNAL);
    if (n <= 0) return false;
    off += static_cast<std::size_t>(n);
  }
  return true;
}

// Reads until EOF, error or `timeout`; `closed` says whether the peer closed.
std::string ReadAll(int fd, std::chrono::milliseconds timeout, bool* closed = nullptr) {
  std::string out;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  if (closed) *closed = false;
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) break;
    char buf[4096];
    const ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
    if (n <= 0) {
      if (closed) *closed = true;
      break;
    }
    out.append(buf, static_cast<std::size_t>(n));
  }
  return out;
}

// Sends `request` on a fresh connection and returns everything until the server closes.
std::string RawExchange(int port, const std::string& request,
                        std::chrono::milliseconds timeout = 3000ms, bool* closed = nullptr) {
  const int fd = Connect(port);
  SendAll(fd, request);
  std::string r = ReadAll(fd, timeout, closed);
  ::close(fd);
  return r;
}

int StatusOf(const std::string& raw) {
  if (raw.rfind("HTTP/1.1 ", 0) != 0 || raw.size() < 12) return -1;
  return std::stoi(raw.substr(9, 3));
}

bool HasHeader(const std::string& raw, const std::string& line) {
  const auto end = raw.find("\r\n\r\n");
  return raw.substr(0, end).find("\r\n" + line) != std::string::npos;
}

void ExpectStillServing(const Running& srv) {
  auto c = srv.Client();
  auto res = c.Get("/fast");
  REQUIRE(res);
  CHECK(res->status == 200);
}

}  // namespace

TEST_CASE("http: routing, path params, query and HEAD", "[http]") {
  Running srv(MakeServer());
  auto c = srv.Client();
  auto res = c.Get("/v1/faces/f017?q=hello%20world");
  REQUIRE(res);
  CHECK(res->status == 200);
  CHECK(res->get_header_value("Content-Type") == "application/json");
  auto j = nlohmann::json::parse(res->body);
  CHECK(j["id"] == "f017");
  CHECK(j["q"] == "hello world");
  CHECK(j["remote"] == "127.0.0.1");

  // REMOTE_ADDR sent by the client is not believed.
  httplib::Headers spoof = {{"REMOTE_ADDR", "6.6.6.6"}};
  res = c.Get("/v1/faces/x", spoof);
  REQUIRE(res);
  CHECK(nlohmann::json::parse(res->body)["remote"] == "127.0.0.1");

  res = c.Head("/v1/faces/f017");
  REQUIRE(res);
  CHECK(res->status == 200);
  CHECK(res->body.empty());

  res = c.Put("/v1/faces/f1", std::string(10, 'x'), "application/json");
  REQUIRE(res);
  CHECK(res->status == 200);
  CHECK(nlohmann::json::parse(res->body)["bytes"] == 10);

  // Keep-alive: many requests over one connection.
  for (int i = 0; i < 5; ++i) {
    res = c.Get("/fast");
    REQUIRE(res);
    CHECK(res->status == 200);
  }
}

TEST_CASE("http: unknown routes and methods answer problem+json 404/405", "[http]") {
  Running srv(MakeServer());
  auto c = srv.Client();
  auto res = c.Get("/nope");
  CHECK(IsProblem(res, 404));

  res = c.Delete("/fast");
  CHECK(IsProblem(res, 405));
  REQUIRE(res);
  CHECK(res->get_header_value("Allow") == "GET, HEAD, OPTIONS");

  res = c.Post("/v1/faces/f1", "{}", "application/json");
  CHECK(IsProblem(res, 405));
  REQUIRE(res);
  CHECK(res->get_header_value("Allow") == "GET, HEAD, PUT, OPTIONS");

  res = c.Options("/v1/faces/f1");
  REQUIRE(res);
  CHECK(res->status == 204);
  CHECK(res->get_header_value("Allow") == "GET, HEAD, PUT, OPTIONS");

  // Methods httplib does not know are a 400, still problem+json, still with a request id.
  const std::string raw = RawExchange(srv.port(), "BREW /fast HTTP/1.1\r\nHost: x\r\n\r\n");
  CHECK(StatusOf(raw) == 400);
  CHECK(HasHeader(raw, "Content-Type: application/problem+json"));
  CHECK(HasHeader(raw, "X-Request-Id: "));
  ExpectStillServing(srv);
}

TEST_CASE("http: HTTP/1.1 needs exactly one Host header (RFC 9112 3.2)", "[http]") {
  Running srv(MakeServer());
  std::string raw = RawExchange(srv.port(), "GET /fast HTTP/1.1\r\nConnection: close\r\n\r\n");
  CHECK(StatusOf(raw) == 400);
  CHECK(HasHeader(raw, "Content-Type: application/problem+json"));
  CHECK(raw.find("needs a Host header field") != std::string::npos);
  raw = RawExchange(srv.port(),
                    "GET /fast HTTP/1.1\r\nHost: a\r\nHost: b\r\nConnection: close\r\n\r\n");
  CHECK(StatusOf(raw) == 400);
  CHECK(raw.find("more than one Host") != std::string::npos);
  // A body that follows a missing Host is not read: the connection closes after the 400.
  bool closed = false;
  raw = RawExchange(srv.port(), "POST /echo HTTP/1.1\r\nContent-Length: 3\r\n\r\nabc", 2000ms,
                    &closed);
  CHECK(StatusOf(raw) == 400);
  CHECK(closed);
  // HTTP/1.0 may omit Host.
  raw = RawExchange(srv.port(), "GET /fast HTTP/1.0\r\n\r\n");
  CHECK(raw.rfind("HTTP/1.", 0) == 0);
  CHECK(raw.substr(9, 3) == "200");
  ExpectStillServing(srv);
}

TEST_CASE("http: X-Request-Id is echoed when valid, generated otherwise", "[http]") {
  Running srv(MakeServer());
  auto c = srv.Client();
  auto res = c.Get("/fast", {{"X-Request-Id", "abc-123_X.y:z"}});
  REQUIRE(res);
  CHECK(res->get_header_value("X-Request-Id") == "abc-123_X.y:z");

  for (const std::string& bad : {std::string(200, 'a'), std::string("has space"),
                                 std::string("semi;colon"), std::string("")}) {
    res = c.Get("/fast", {{"X-Request-Id", bad}});
    REQUIRE(res);
    const std::string id = res->get_header_value("X-Request-Id");
    CHECK(id.size() == 32);
    CHECK(id.find_first_not_of("0123456789abcdef") == std::string::npos);
  }
  // Generated ids differ; they are on errors too, and handlers see the same id.
  auto a = c.Get("/nope");
  auto b = c.Get("/nope");
  REQUIRE(a);
  REQUIRE(b);
  CHECK(a->get_header_value("X-Request-Id") != b->get_header_value("X-Request-Id"));
  res = c.Get("/v1/faces/q", {{"X-Request-Id", "trace-1"}});
  REQUIRE(res);
  CHECK(nlohmann::json::parse(res->body)["request_id"] == "trace-1");
}

TEST_CASE("http: chunked request bodies are rejected before reading", "[http]") {
  Running srv(MakeServer());
  bool closed = false;
  const std::string raw = RawExchange(
      srv.port(), "POST /echo HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n", 2000ms,
      &closed);
  CHECK(StatusOf(raw) == 411);
  CHECK(HasHeader(raw, "Content-Type: application/problem+json"));
  CHECK(HasHeader(raw, "Connection: close"));
  CHECK(closed);
  // Chunked on a route without a body: 413.
  CHECK(StatusOf(RawExchange(srv.port(),
                             "POST /nobody HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: "
                             "chunked\r\n\r\n5\r\nhello\r\n0\r\n\r\n")) == 413);
  // Both Content-Length and Transfer-Encoding (a smuggling pattern).
  CHECK(StatusOf(RawExchange(srv.port(),
                             "POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 3\r\n"
                             "Transfer-Encoding: chunked\r\n\r\n")) == 411);
  ExpectStillServing(srv);
}

TEST_CASE("http: compressed request bodies are rejected with 415", "[http]") {
  Running srv(MakeServer());
  const std::string raw = RawExchange(srv.port(),
                                      "POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 4\r\n"
                                      "Content-Encoding: gzip\r\n\r\n");
  CHECK(StatusOf(raw) == 415);
  CHECK(HasHeader(raw, "Accept-Encoding: identity"));
  CHECK(HasHeader(raw, "Content-Type: application/problem+json"));
  auto c = srv.Client();
  auto res = c.Post("/echo", {{"Content-Encoding", "br"}}, "abcd", "text/plain");
  CHECK(IsProblem(res, 415));
  ExpectStillServing(srv);
}

TEST_CASE("http: answers are never brotli-compressed (the library's quality 11 is too slow)",
          "[http]") {
  Running srv(MakeServer());
  auto c = srv.Client();
  c.set_decompress(false);
  for (const char* accept : {"br", "gzip, deflate, br", "br;q=1.0, gzip;q=0.5", "BR, x-br"}) {
    CAPTURE(accept);
    auto res = c.Get("/v1/faces/f1", {{"Accept-Encoding", accept}});
    REQUIRE(res);
    CHECK(res->status == 200);
    const std::string encoding = res->get_header_value("Content-Encoding");
    CHECK(encoding.find("br") == std::string::npos);
    const bool gzip = std::string_view(accept).find("gzip") != std::string_view::npos;
    CHECK(encoding == (gzip ? "gzip" : ""));
  }
  // Without "br" the library's own choice stands (gzip when asked for), except that q=0
  // refuses a coding (RFC 9110 12.4.2).
  auto res = c.Get("/v1/faces/f1", {{"Accept-Encoding", "gzip"}});
  REQUIRE(res);
  CHECK(res->get_header_value("Content-Encoding") == "gzip");
  for (const char* refused : {"gzip;q=0", "gzip; q=0.0", "*;q=0, gzip;Q=0.000"}) {
    CAPTURE(refused);
    res = c.Get("/v1/faces/f1", {{"Accept-Encoding", refused}});
    REQUIRE(res);
    CHECK(res->get_header_value("Content-Encoding").empty());
  }
  res = c.Get("/v1/faces/f1", {{"Accept-Encoding", "gzip;q=0.5"}});
  REQUIRE(res);
  CHECK(res->get_header_value("Content-Encoding") == "gzip");
}

TEST_CASE("http: a gzip'd answer says Vary: Accept-Encoding and has its own ETag; 304s match",
          "[http]") {
  spdlog::set_level(spdlog::level::warn);
  auto s = std::make_unique<HttpServer>(FastOptions(), std::make_shared<smiled::server::Metrics>());
  // One route per content type the service sends, each with an ETag and If-None-Match.
  const std::vector<std::pair<std::string, std::string>> types = {
      {"json", "application/json"},
      {"html", "text/html; charset=utf-8"},
      {"svg", "image/svg+xml; charset=utf-8"},
      {"glb", "model/gltf-binary"},
      {"js", "text/javascript; charset=utf-8"}};
  for (const auto& [name, type] : types) {
    s->Route("GET", "/" + name, PublicRoute("/" + name), [type = type](const HttpRequest& r) {
      const std::string etag = "\"v1-abc\"";
      HttpResponse out = HttpResponse::Text(200, type, std::string(2000, 'x'));
      if (r.Header("if-none-match").value_or("") == etag) out = HttpResponse::Text(304, type, "");
      out.headers.emplace_back("ETag", etag);
      return out;
    });
  }
  Running srv(std::move(s));
  auto c = srv.Client();
  c.set_decompress(false);
  for (const auto& [name, type] : types) {
    for (const char* accept : {"gzip", "gzip, deflate, br", "identity", ""}) {
      CAPTURE(name, accept);
      httplib::Headers h;
      if (*accept != '\0') h.emplace("Accept-Encoding", accept);
      auto res = c.Get("/" + name, h);
      REQUIRE(res);
      REQUIRE(res->status == 200);
      const bool gzipped = res->get_header_value("Content-Encoding") == "gzip";
      const bool compressible = type == "application/json" || type.rfind("text/", 0) == 0;
      CHECK(gzipped == (compressible && std::string_view(accept).find("gzip") == 0));
      CHECK(res->get_header_value("Vary") == (compressible ? "Accept-Encoding" : ""));
      const std::string etag = res->get_header_value("ETag");
      CHECK(etag == (gzipped ? "\"v1-abc-gzip\"" : "\"v1-abc\""));
      // Revalidating with the validator it got gives a 304 with that same validator.
      h.emplace("If-None-Match", etag);
      auto again = c.Get("/" + name, h);
      REQUIRE(again);
      CHECK(again->status == 304);
      CHECK(again->get_header_value("ETag") == etag);
      CHECK(again->get_header_value("Vary") == res->get_header_value("Vary"));
    }
  }
}

TEST_CASE("http: If-None-Match compares weakly, takes lists and *", "[http]") {
  auto with = [](std::string value) {
    HttpRequest r;
    r.headers.emplace("if-none-match", std::move(value));
    return r;
  };
  const std::string etag = "\"m7-abc\"";
  CHECK(MatchesIfNoneMatch(with(etag), etag));
  CHECK(MatchesIfNoneMatch(with("W/" + etag), etag));
  CHECK(MatchesIfNoneMatch(with("\"x\", " + etag), etag));
  CHECK(MatchesIfNoneMatch(with("\"x\",W/" + etag + " , \"y\""), etag));
  CHECK(MatchesIfNoneMatch(with("*"), etag));
  CHECK_FALSE(MatchesIfNoneMatch(with("\"m7-ab\""), etag));
  CHECK_FALSE(MatchesIfNoneMatch(with("\"x\", \"y\""), etag));
  CHECK_FALSE(MatchesIfNoneMatch(HttpRequest{}, etag));
}

TEST_CASE("http: coding names are case-insensitive; HEAD does not offer ranges", "[http]") {
  Running srv(MakeServer());
  auto c = srv.Client();
  c.set_decompress(false);
  for (const char* accept : {"GZIP", "Gzip, deflate", "x, GZip;Q=1"}) {
    CAPTURE(accept);
    auto res = c.Get("/v1/faces/f1", {{"Accept-Encoding", accept}});
    REQUIRE(res);
    CHECK(res->get_header_value("Content-Encoding") == "gzip");
  }
  auto refused = c.Get("/v1/faces/f1", {{"Accept-Encoding", "GZIP;Q=0"}});
  REQUIRE(refused);
  CHECK(refused->get_header_value("Content-Encoding").empty());
  // Ranges are ignored, so no answer may advertise them (the library's HEAD said "bytes").
  auto head = c.Head("/v1/faces/f1");
  REQUIRE(head);
  CHECK(head->get_header_value("Accept-Ranges") == "none");
  auto get = c.Get("/v1/faces/f1");
  REQUIRE(get);
  CHECK(get->get_header_value("Accept-Ranges") == "none");
}

TEST_CASE("http: Range is ignored: the whole answer, as a 200 (never a slice labelled 200)",
          "[http]") {
  Running srv(MakeServer());
  auto c = srv.Client();
  const auto full = c.Get("/v1/faces/f1", {{"X-Request-Id", "range-1"}});
  REQUIRE(full);
  for (const char* range :
       {"bytes=0-9", "bytes=5-", "bytes=-3", "bytes=0-1,4-6", "bytes=999999-"}) {
    CAPTURE(range);
    auto res = c.Get("/v1/faces/f1", {{"Range", range}, {"X-Request-Id", "range-1"}});
    REQUIRE(res);
    CHECK(res->status == 200);
    CHECK(res->body == full->body);
    CHECK_FALSE(res->has_header("Content-Range"));
  }
  auto post = c.Post("/echo", {{"Range", "bytes=0-1"}}, "abcdef", "text/plain");
  REQUIRE(post);
  CHECK(post->status == 200);
  CHECK(post->body == "abcdef");
}

TEST_CASE("http: form bodies are rejected with 415, not parsed into query parameters", "[http]") {
  Running srv(MakeServer());
  auto c = srv.Client();
  auto res = c.Post("/echo?q=1", "a=1&b=2", "application/x-www-form-urlencoded");
  CHECK(IsProblem(res, 415));
  res = c.Post("/echo", "a=1", "Application/X-WWW-Form-Urlencoded ; charset=utf-8");
  CHECK(IsProblem(res, 415));
  res = c.Post("/echo", "--x\r\n\r\n1\r\n--x--\r\n", "multipart/form-data; boundary=x");
  CHECK(IsProblem(res, 415));
  // The same bytes as another media type reach the handler unchanged.
  res = c.Post("/echo", "a=1&b=2", "text/plain");
  REQUIRE(res);
  CHECK(res->status == 200);
  CHECK(res->body.find("a=1&b=2") != std::string::npos);
  ExpectStillServing(srv);
}

TEST_CASE("http: Content-Length is required, capped and checked before the body", "[http]") {
  Running srv(MakeServer());
  // Missing on a body route: 411.
  std::string raw = RawExchange(srv.port(), "POST /echo HTTP/1.1\r\nHost: x\r\n\r\n");
  CHECK(StatusOf(raw) == 411);
  CHECK(HasHeader(raw, "Content-Type: application/problem+json"));

  // Above the cap: 413 from the headers alone (the 10 MB body is never sent).
  const auto t0 = std::chrono::steady_clock::now();
  bool closed = false;
  raw = RawExchange(srv.port(),
                    "PUT /v1/faces/f1 HTTP/1.1\r\nHost: x\r\nContent-Length: 10485760\r\n\r\n",
                    2000ms, &closed);
  CHECK(StatusOf(raw) == 413);
  CHECK(closed);
  CHECK(std::chrono::steady_clock::now() - t0 < 1500ms);

  // Expect: 100-continue is answered with the 413 instead of 100.
  raw = RawExchange(srv.port(),
                    "POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 5000\r\n"
                    "Expect: 100-continue\r\n\r\n");
  CHECK(StatusOf(raw) == 413);
  CHECK(raw.find("100 Continue") == std::string::npos);

  // Junk and duplicate lengths: 400.
  CHECK(StatusOf(RawExchange(
            srv.port(), "POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: -1\r\n\r\n")) == 400);
  CHECK(StatusOf(RawExchange(srv.port(),
                             "POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 2\r\n"
                             "Content-Length: 3\r\n\r\nabc")) == 400);

  // A body on a route that takes none: 413; an empty body (or none at all) is fine and
  // does not wait for EOF.
  auto c = srv.Client();
  CHECK(IsProblem(c.Post("/nobody", "x", "text/plain"), 413));
  auto res = c.Post("/nobody", "", "text/plain");
  REQUIRE(res);
  CHECK(res->status == 200);
  const auto t1 = std::chrono::steady_clock::now();
  raw = RawExchange(srv.port(), "POST /nobody HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n",
                    2000ms);
  CHECK(StatusOf(raw) == 200);
  CHECK(std::chrono::steady_clock::now() - t1 < 500ms);

  // Within the cap, the body arrives whole.
  res = c.Post("/echo", std::string(1024, 'z'), "text/plain");
  REQUIRE(res);
  CHECK(res->status == 200);
  CHECK(res->body == std::string(1024, 'z'));
  CHECK(IsProblem(c.Post("/echo", std::string(1025, 'z'), "text/plain"), 413));
  ExpectStillServing(srv);
}

TEST_CASE("http: a throwing handler yields a clean 500 without internals", "[http]") {
  Running srv(MakeServer());
  auto c = srv.Client();
  for (const char* path : {"/throw", "/throw-int"}) {
    auto res = c.Get(path);
    CHECK(IsProblem(res, 500));
    REQUIRE(res);
    CHECK_FALSE(res->has_header("EXCEPTION_WHAT"));
    CHECK(res->body.find("secret") == std::string::npos);
    CHECK(res->body.find("shadow") == std::string::npos);
  }
  ExpectStillServing(srv);
}

TEST_CASE("http: weird paths are answered 400/404/414 cleanly", "[http]") {
  Running srv(MakeServer());
  auto get = [&](const std::string& target) {
    return StatusOf(RawExchange(
        srv.port(), "GET " + target + " HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"));
  };
  CHECK(get("/v1/faces/..") == 400);
  CHECK(get("/v1/faces/%2e%2e") == 400);
  CHECK(get("/../../etc/passwd") == 400);
  CHECK(get("/v1/faces/./x") == 400);
  CHECK(get("/v1/faces/a%00b") == 400);
  CHECK(get("/v1/faces/a%0d%0aSet-Cookie:x") == 400);
  CHECK(get("/v1/faces/%ff%fe") == 400);  // not UTF-8
  CHECK(get("/v1/faces/caf%c3%a9") == 200);
  std::string long_path(3001, 'a');
  long_path[0] = '/';
  CHECK(get(long_path) == 414);  // our decoded-path cap
  long_path.assign(9001, 'a');
  long_path[0] = '/';
  CHECK(get(long_path) == 414);  // httplib's request-line cap
  CHECK(get("/etc/passwd") == 404);
  CHECK(get("*") == 400);
  ExpectStillServing(srv);
}

TEST_CASE("http: header count and size limits", "[http]") {
  Running srv(MakeServer());
  std::string many = "GET /fast HTTP/1.1\r\nHost: x\r\n";
  for (int i = 0; i < 150; ++i) many += "X-H" + std::to_string(i) + ": v\r\n";
  CHECK(StatusOf(RawExchange(srv.port(), many + "\r\n")) == 431);

  std::string big = "GET /fast HTTP/1.1\r\nHost: x\r\n";
  for (int i = 0; i < 20; ++i)
    big += "X-Big" + std::to_string(i) + ": " + std::string(4000, 'b') + "\r\n";
  const std::string raw = RawExchange(srv.port(), big + "\r\n");
  CHECK(StatusOf(raw) == 431);
  // A single header line above httplib's 8192-byte limit is a 400.
  CHECK(StatusOf(RawExchange(srv.port(), "GET /fast HTTP/1.1\r\nX-Long: " + std::string(9000, 'l') +
                                             "\r\n\r\n")) == 400);
  ExpectStillServing(srv);
}

TEST_CASE("http: a full queue answers 503 with Retry-After", "[http]") {
  HttpServerOptions o = FastOptions();
  o.threads = 1;
  o.max_queued = 1;
  o.keep_alive_timeout_ms = 2000ms;
  o.read_timeout_ms = 3000ms;
  auto s = MakeServer(o);
  std::atomic<int> entered{0};
  std::promise<void> release_promise;
  std::shared_future<void> release = release_promise.get_future().share();
  s->Route("GET", "/slow", PublicRoute(), [&](const HttpRequest&) {
    ++entered;
    release.wait_for(5s);
    return HttpResponse::Json(200, R"({"slow":true})");
  });
  Running srv(std::move(s));

  // A occupies the only worker.
  auto a = std::async(std::launch::async, [&] {
    auto c = srv.Client();
    auto r = c.Get("/slow");
    return r ? r->status : -1;
  });
  for (int i = 0; i < 200 && entered.load() == 0; ++i) std::this_thread::sleep_for(10ms);
  REQUIRE(entered.load() == 1);
  // B waits in the queue (its request is already sent).
  const int b = Connect(srv.port());
  SendAll(b, "GET /fast HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  std::this_thread::sleep_for(100ms);
  // C finds the queue full.
  auto c = srv.Client();
  auto res = c.Get("/fast");
  CHECK(IsProblem(res, 503));
  REQUIRE(res);
  CHECK(res->get_header_value("Retry-After") == "1");
  CHECK(res->get_header_value("X-Request-Id").size() == 32);

  release_promise.set_value();
  CHECK(a.get() == 200);
  const std::string braw = ReadAll(b, 3000ms);
  ::close(b);
  CHECK(StatusOf(braw) == 200);
  const std::string metrics = srv.server().metrics()->Render();
  CHECK(metrics.find("smiled_http_connections_rejected_total{reason=\"queue_full\"} 1") !=
        std::string::npos);
  ExpectStillServing(srv);
}

TEST_CASE("http: a slow-headers client is cut off and others are served", "[http]") {
  HttpServerOptions o = FastOptions();
  o.threads = 2;
  o.read_timeout_ms = 600ms;
  Running srv(MakeServer(o));
  const int fd = Connect(srv.port());
  SendAll(fd, "GET /fast HTTP/1.1\r\n");
  const auto t0 = std::chrono::steady_clock::now();
  bool cut = false;
  // Trickle a header byte every 100 ms: each read is fast, but the total is capped.
  for (int i = 0; i < 40; ++i) {
    if (!SendAll(fd, "X-Slow-" + std::to_string(i) + ": y\r\n")) {
      cut = true;
      break;
    }
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 100) > 0) {
      cut = true;
      break;
    }
    if (i == 2) ExpectStillServing(srv);  // meanwhile, others are answered
  }
  const auto elapsed = std::chrono::steady_clock::now() - t0;
  CHECK(cut);
  CHECK(elapsed < 2000ms);
  const std::string raw = ReadAll(fd, 1000ms);
  ::close(fd);
  CHECK((raw.empty() || StatusOf(raw) == 408));
  ExpectStillServing(srv);

  // A connection that sends nothing is closed after the keep-alive timeout.
  bool closed = false;
  const std::string idle = RawExchange(srv.port(), "", 2000ms, &closed);
  CHECK(closed);
  CHECK(idle.empty());
  ExpectStillServing(srv);
}

TEST_CASE("http: graceful stop finishes an in-flight request", "[http]") {
  auto s = MakeServer();
  std::atomic<bool> entered{false};
  s->Route("GET", "/slow", PublicRoute(), [&](const HttpRequest&) {
    entered = true;
    std::this_thread::sleep_for(400ms);
    return HttpResponse::Json(200, R"({"done":true})");
  });
  Running srv(std::move(s));
  auto pending = std::async(std::launch::async, [&] {
    auto c = srv.Client();
    auto r = c.Get("/slow");
    return r ? r->status : -1;
  });
  for (int i = 0; i < 200 && !entered.load(); ++i) std::this_thread::sleep_for(5ms);
  REQUIRE(entered.load());
  const auto t0 = std::chrono::steady_clock::now();
  srv.StopAndJoin();
  CHECK(pending.get() == 200);
  CHECK(srv.status().ok());
  CHECK(std::chrono::steady_clock::now() - t0 < 2000ms);
  // Not accepting any more.
  httplib::Client c("127.0.0.1", srv.port());
  c.set_connection_timeout(0, 300000);
  CHECK_FALSE(c.Get("/fast"));
}

TEST_CASE("http: Stop before Listen, and SIGTERM via SignalWatcher", "[http]") {
  {
    auto s = MakeServer();
    REQUIRE(s->Bind("127.0.0.1", 0).ok());
    s->Stop();
    CHECK(s->Listen().ok());  // returns at once
  }
  Running srv(MakeServer());
  std::atomic<int> seen{0};
  auto watcher = smiled::server::SignalWatcher::Start([&](int sig) {
    seen = sig;
    srv.server().Stop();
  });
  REQUIRE(watcher.has_value());
  CHECK_FALSE(smiled::server::SignalWatcher::Start([](int) {}).has_value());  // one at a time
  ExpectStillServing(srv);
  std::raise(SIGTERM);
  srv.StopAndJoin();  // Listen() returned (the watcher's Stop or ours)
  for (int i = 0; i < 100 && seen.load() == 0; ++i) std::this_thread::sleep_for(10ms);
  CHECK(seen.load() == SIGTERM);
  CHECK((*watcher)->signals_received() == 1);
}

TEST_CASE("http: StopHooks run on the first signal, or at once when added after it", "[http]") {
  auto stop = smiled::server::StopHooks::Start();
  REQUIRE(stop.has_value());
  std::atomic<int> early{0}, removed{0}, late{0};
  const auto keep = (*stop)->Add([&] { ++early; });
  {
    const auto gone = (*stop)->Add([&] { ++removed; });
  }  // its handle is destroyed
  CHECK_FALSE((*stop)->stopping());
  std::raise(SIGTERM);
  for (int i = 0; i < 200 && !(*stop)->stopping(); ++i) std::this_thread::sleep_for(10ms);
  REQUIRE((*stop)->stopping());
  CHECK(early.load() == 1);
  CHECK(removed.load() == 0);
  // Registered after the signal (e.g. the HTTP server once start-up work is done): runs now.
  const auto after = (*stop)->Add([&] { ++late; });
  CHECK(late.load() == 1);
  CHECK(early.load() == 1);  // the first signal's hooks ran once
}

TEST_CASE("http: Bind errors name the address and the reason", "[http]") {
  Running srv(MakeServer());
  HttpServer second(FastOptions(), nullptr);
  const smiled::Status s = second.Bind("127.0.0.1", srv.port());
  REQUIRE_FALSE(s.ok());
  CHECK(s.message().find("127.0.0.1:" + std::to_string(srv.port())) != std::string::npos);
  CHECK(s.message().find("in use") != std::string::npos);
  HttpServer third(FastOptions(), nullptr);
  const smiled::Status bad = third.Bind("no-such-host.invalid", 0);
  CHECK_FALSE(bad.ok());
  CHECK(bad.message().find("no-such-host.invalid") != std::string::npos);
  HttpServerOptions zero = FastOptions();
  zero.threads = 0;
  HttpServer fourth(zero, nullptr);
  CHECK(fourth.Bind("127.0.0.1", 0).code() == smiled::StatusCode::kInvalidArgument);
}

TEST_CASE("http: problem helpers", "[http]") {
  using smiled::Status;
  auto r = smiled::server::Problem(422, "", "bad", {{"responses[3].quality", "must be 1..7"}});
  CHECK(r.status == 422);
  CHECK(r.content_type == "application/problem+json");
  auto j = nlohmann::json::parse(r.body);
  CHECK(j["title"] == "Unprocessable Content");
  CHECK(j["type"] == "about:blank");
  CHECK(j["errors"][0]["path"] == "responses[3].quality");
  auto p = smiled::server::ProblemFromStatus(Status::InvalidArgument("must be finite", "x.y"));
  CHECK(p.status == 422);
  CHECK(nlohmann::json::parse(p.body)["errors"][0]["path"] == "x.y");
  auto internal = smiled::server::ProblemFromStatus(Status::Internal("invariant in foo.cpp:12"));
  CHECK(internal.status == 500);
  CHECK(internal.body.find("foo.cpp") == std::string::npos);
  auto busy = smiled::server::ProblemFromStatus(Status::Unavailable("disk full"));
  CHECK(busy.status == 503);
  CHECK(busy.body.find("disk full") != std::string::npos);
  CHECK(smiled::server::HttpStatusFor(smiled::StatusCode::kNotFound) == 404);
  CHECK(smiled::server::HttpStatusFor(smiled::StatusCode::kAlreadyExists) == 409);
  CHECK(smiled::server::HttpStatusFor(smiled::StatusCode::kResourceExhausted) == 413);
}
