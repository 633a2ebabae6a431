// tests/server/admission_test.cpp — the edge's admission rules as a pure function (no
// sockets): one table of request heads and the status, reason and closing each gets.
// Socket-level behaviour (timeouts, caps while reading, 503 on overflow) stays in
// http_test.cpp and tests/integration/hostile.sh.
#include "server/http/admission.h"

#include <regex>
#include <string>
#include <utility>
#include <vector>

#include <catch2/catch.hpp>

#include "server/http/auth.h"

namespace {

using smiled::server::AdmissionDecision;
using smiled::server::AdmissionLimits;
using smiled::server::Admit;
using smiled::server::HttpResponse;
using smiled::server::RequestHead;
using smiled::server::Role;
using smiled::server::RouteEntry;
using smiled::server::RouteOptions;
using smiled::server::TokenStore;

constexpr const char* kAdmin = "admin-0123456789abcdef";
constexpr const char* kClient = "client-0123456789abcdef";

RouteEntry MakeRoute(std::string method, std::string pattern, Role role, std::size_t body) {
  RouteEntry r;
  r.method = std::move(method);
  r.pattern = pattern;
  r.re = std::regex(pattern, std::regex::ECMAScript);
  r.literal_prefix = smiled::server::LiteralPrefix(pattern);
  r.options = RouteOptions{role, body, pattern};
  r.handler = [](const smiled::server::HttpRequest&) { return HttpResponse{}; };
  return r;
}

const std::vector<RouteEntry>& Routes() {
  static const std::vector<RouteEntry> routes = {
      MakeRoute("GET", "/healthz", Role::kNone, 0),
      MakeRoute("GET", "/v1/faces/([^/]+)", Role::kClient, 0),
      MakeRoute("PUT", "/v1/faces/([^/]+)", Role::kAdmin, 1 << 16),
      MakeRoute("POST", "/v1/responses", Role::kNone, 1 << 20),
      MakeRoute("POST", "/v1/rigs", Role::kNone, 1 << 20),
      MakeRoute("POST", "/nobody", Role::kNone, 0),
  };
  return routes;
}

const TokenStore& Tokens() {
  static const TokenStore tokens = [] {
    TokenStore t;
    REQUIRE(t.AddFromSpec(std::string("admin:") + kAdmin + ",client:" + kClient).ok());
    return t;
  }();
  return tokens;
}

using Headers = std::vector<std::pair<std::string, std::string>>;

RequestHead Head(std::string method, std::string path, Headers extra = {},
                 std::string version = "HTTP/1.1") {
  RequestHead h;
  h.method = std::move(method);
  h.path = std::move(path);
  h.version = std::move(version);
  h.headers.emplace_back("Host", "x");
  for (auto& kv : extra) h.headers.push_back(std::move(kv));
  return h;
}

std::string Bearer(const char* token) { return std::string("Bearer ") + token; }

struct Case {
  const char* what;
  RequestHead head;
  int status;          // 0 = admitted
  const char* detail;  // a substring of the problem detail ("" = not checked)
  bool close;          // the connection must close after the answer
};

AdmissionDecision Run(const RequestHead& head, AdmissionLimits limits = {}) {
  limits.max_path_bytes = 64;
  limits.max_header_count = 8;
  return Admit(head, Routes(), Tokens(), limits);
}

}  // namespace

TEST_CASE("admission: the rules in order, as a table", "[admission]") {
  const std::string admin = Bearer(kAdmin);
  const std::string client = Bearer(kClient);
  const Headers json_cl = {{"Content-Type", "application/json"}, {"Content-Length", "10"}};
  Headers many;
  for (int i = 0; i < 9; ++i) many.emplace_back("X-H" + std::to_string(i), "v");
  const std::vector<Case> cases = {
      {"plain GET", Head("GET", "/healthz"), 0, "", false},
      {"HEAD on a GET route", Head("HEAD", "/healthz"), 0, "", false},
      {"path too long", Head("GET", "/" + std::string(80, 'a')), 414, "longer than 64", false},
      {"relative target", Head("GET", "healthz"), 400, "absolute path", false},
      {"NUL in the path", Head("GET", std::string("/healthz\0", 9)), 400, "control", false},
      {"CR LF in the path", Head("GET", "/v1/faces/\r\nX: 1"), 400, "control", false},
      {"C1 control (8-bit CSI) in the path",
       Head("GET",
            "/v1/faces/\xc2\x9b"
            "31m"),
       400, "control", false},
      {"invalid UTF-8 (0xFF)", Head("GET", "/v1/faces/\xff\xfe"), 400, "UTF-8", false},
      {"overlong UTF-8 '.'", Head("GET", "/v1/faces/\xc0\xae"), 400, "UTF-8", false},
      {"truncated UTF-8", Head("GET", "/v1/faces/\xe2\x82"), 400, "UTF-8", false},
      {"UTF-8 surrogate", Head("GET", "/v1/faces/\xed\xa0\x80"), 400, "UTF-8", false},
      {"valid UTF-8 is fine",
       Head("GET", "/v1/faces/\xc3\xa9t\xc3\xa9", {{"Authorization", client}}), 0, "", false},
      {"'..' segment", Head("GET", "/v1/../etc/passwd"), 400, "segments", false},
      {"'.' segment", Head("GET", "/v1/./faces"), 400, "segments", false},
      {"too many header fields", Head("GET", "/healthz", many), 431, "more than 8", false},
      {"HTTP/1.1 without Host", RequestHead{"GET", "/healthz", "HTTP/1.1", {}}, 400, "Host", false},
      {"HTTP/1.1 with two Host", Head("GET", "/healthz", {{"host", "y"}}), 400,
       "more than one Host", false},
      {"HTTP/1.0 without Host", RequestHead{"GET", "/healthz", "HTTP/1.0", {}}, 0, "", false},
      {"HTTP/1.0 with two Host", Head("GET", "/healthz", {{"Host", "y"}}, "HTTP/1.0"), 400, "Host",
       false},
      {"Host with a space", RequestHead{"GET", "/healthz", "HTTP/1.1", {{"Host", "a b"}}}, 400,
       "host[:port]", false},
      {"Host with a control byte", RequestHead{"GET", "/healthz", "HTTP/1.1", {{"Host", "a\x01b"}}},
       400, "control", false},
      {"Host with a path", RequestHead{"GET", "/healthz", "HTTP/1.1", {{"Host", "a/b"}}}, 400,
       "host[:port]", false},
      {"Host with a bad port", RequestHead{"GET", "/healthz", "HTTP/1.1", {{"Host", "a:8x"}}}, 400,
       "host[:port]", false},
      {"Host with a port", RequestHead{"GET", "/healthz", "HTTP/1.1", {{"Host", "127.0.0.1:80"}}},
       0, "", false},
      {"Host as an IPv6 literal",
       RequestHead{"GET", "/healthz", "HTTP/1.1", {{"Host", "[::1]:8080"}}}, 0, "", false},
      {"Host as an unclosed IPv6 literal",
       RequestHead{"GET", "/healthz", "HTTP/1.1", {{"Host", "[::1"}}}, 400, "host[:port]", false},
      {"NUL in a header value", Head("GET", "/healthz", {{"X-A", std::string("a\0b", 3)}}), 400,
       "X-A header field contains control", false},
      {"ESC in a header value", Head("GET", "/healthz", {{"User-Agent", "\x1b[31m"}}), 400,
       "control", false},
      {"HTAB and obs-text in a value are fine",
       Head("GET", "/healthz", {{"User-Agent", "a\tb \xc3\xa9"}}), 0, "", false},
      {"space before the colon", Head("GET", "/healthz", {{"X-A ", "1"}}), 400, "not a token",
       false},
      {"no Host, body pending: close",
       RequestHead{"POST", "/v1/responses", "HTTP/1.1", {{"Content-Length", "5"}}}, 400, "Host",
       true},
      {"unknown path", Head("GET", "/nope"), 404, "no resource", false},
      {"unknown method token", Head("BREW", "/healthz"), 405, "BREW", false},
      {"wrong method", Head("DELETE", "/healthz"), 405, "not allowed", false},
      {"OPTIONS lists the methods", Head("OPTIONS", "/v1/faces/a"), 204, "", false},
      {"no token on a client route", Head("GET", "/v1/faces/a"), 401, "required", false},
      {"Basic instead of Bearer", Head("GET", "/v1/faces/a", {{"Authorization", "Basic x"}}), 401,
       "not valid", false},
      {"empty bearer", Head("GET", "/v1/faces/a", {{"Authorization", "Bearer "}}), 401, "", false},
      {"prefix of a token",
       Head("GET", "/v1/faces/a", {{"Authorization", client.substr(0, client.size() - 1)}}), 401,
       "not valid", false},
      {"token plus suffix", Head("GET", "/v1/faces/a", {{"Authorization", client + "x"}}), 401,
       "not valid", false},
      {"two Authorization headers",
       Head("GET", "/v1/faces/a", {{"Authorization", client}, {"Authorization", client}}), 401, "",
       false},
      {"client token on an admin route",
       Head("PUT", "/v1/faces/a", {{"Authorization", client}, {"Content-Length", "2"}}), 403,
       "admin role", true},
      {"admin token on a client route", Head("GET", "/v1/faces/a", {{"Authorization", admin}}), 0,
       "", false},
      {"chunked on a body route", Head("POST", "/v1/responses", {{"Transfer-Encoding", "chunked"}}),
       411, "Transfer-Encoding", true},
      {"chunked on a route without body",
       Head("GET", "/healthz", {{"Transfer-Encoding", "chunked"}}), 413, "no request body", true},
      {"CL + TE (smuggling)",
       Head("POST", "/v1/responses", {{"Content-Length", "3"}, {"Transfer-Encoding", "chunked"}}),
       411, "", true},
      {"duplicate Content-Length",
       Head("POST", "/v1/responses", {{"Content-Length", "3"}, {"Content-Length", "5"}}), 400,
       "one decimal number", true},
      {"duplicate equal Content-Length",
       Head("POST", "/v1/responses", {{"Content-Length", "3"}, {"Content-Length", "3"}}), 400,
       "one decimal number", true},
      {"negative Content-Length", Head("POST", "/v1/responses", {{"Content-Length", "-1"}}), 400,
       "", true},
      {"Content-Length 10^23",
       Head("POST", "/v1/responses", {{"Content-Length", "100000000000000000000000"}}), 400, "",
       true},
      {"gzip body",
       Head("POST", "/v1/responses", {{"Content-Encoding", "gzip"}, {"Content-Length", "9"}}), 415,
       "compressed", true},
      {"no Content-Length on a body route", Head("POST", "/v1/responses"), 411, "Content-Length",
       true},
      {"body over the route cap", Head("POST", "/v1/responses", {{"Content-Length", "1048577"}}),
       413, "at most 1048576", true},
      {"form body",
       Head("POST", "/v1/responses",
            {{"Content-Type", "application/x-www-form-urlencoded"}, {"Content-Length", "3"}}),
       415, "form bodies", true},
      {"multipart body",
       Head("POST", "/v1/rigs",
            {{"Content-Type", "multipart/form-data; boundary=x"}, {"Content-Length", "3"}}),
       415, "form bodies", true},
      {"form body, mixed case, parameters",
       Head("POST", "/v1/responses",
            {{"Content-Type", " Application/X-WWW-Form-Urlencoded ; charset=utf-8"},
             {"Content-Length", "3"}}),
       415, "form bodies", true},
      {"JSON body within the cap", Head("POST", "/v1/responses", json_cl), 0, "", false},
      {"body on a route without body", Head("POST", "/nobody", {{"Content-Length", "4"}}), 413,
       "no request body", true},
      {"no body, no length on a route without body", Head("POST", "/nobody"), 0, "", false},
  };
  for (const Case& c : cases) {
    INFO(c.what);
    const AdmissionDecision d = Run(c.head);
    if (c.status == 0) {
      CHECK(d.admitted);
      CHECK_FALSE(d.close_connection);
      continue;
    }
    CHECK_FALSE(d.admitted);
    CHECK(d.response.status == c.status);
    CHECK(d.close_connection == c.close);
    if (c.status != 204) {
      CHECK(d.response.content_type == "application/problem+json");
      CHECK(d.response.body.find(c.detail) != std::string::npos);
    }
  }
}

TEST_CASE("admission: what an admitted request carries", "[admission]") {
  AdmissionDecision d = Run(Head("GET", "/v1/faces/f-1", {{"authorization", Bearer(kClient)}}));
  REQUIRE(d.admitted);
  REQUIRE(d.route != nullptr);
  CHECK(d.route->options.metric_name == "/v1/faces/([^/]+)");
  CHECK(d.path_params == std::vector<std::string>{"f-1"});
  CHECK(d.role == Role::kClient);
  CHECK_FALSE(d.assume_empty_body);

  // No Content-Length on a POST without body: the server must not read until EOF.
  d = Run(Head("POST", "/nobody"));
  REQUIRE(d.admitted);
  CHECK(d.assume_empty_body);

  // Open mode (no tokens): every role granted, as admin.
  const TokenStore open;
  d = Admit(Head("PUT", "/v1/faces/a", {{"Content-Length", "2"}}), Routes(), open, {});
  REQUIRE(d.admitted);
  CHECK(d.role == Role::kAdmin);
}

TEST_CASE("admission: the Allow list and the route on rejections", "[admission]") {
  auto allow = [](const AdmissionDecision& d) {
    for (const auto& [k, v] : d.response.headers) {
      if (k == "Allow") return v;
    }
    return std::string("(none)");
  };
  CHECK(allow(Run(Head("DELETE", "/healthz"))) == "GET, HEAD, OPTIONS");
  CHECK(allow(Run(Head("OPTIONS", "/v1/faces/a"))) == "GET, HEAD, PUT, OPTIONS");
  // An auth failure still names the route (metrics and logs use it); a 404 does not.
  const AdmissionDecision unauth = Run(Head("GET", "/v1/faces/a"));
  REQUIRE(unauth.route != nullptr);
  CHECK(unauth.route->method == "GET");
  bool www = false;
  for (const auto& [k, v] : unauth.response.headers) www |= k == "WWW-Authenticate";
  CHECK(www);
  CHECK(Run(Head("GET", "/nope")).route == nullptr);
  CHECK(Run(RequestHead{"GET", "/healthz", "HTTP/1.1", {}}).route == nullptr);
}

TEST_CASE("admission: the route cap and the server cap, whichever is smaller", "[admission]") {
  AdmissionLimits limits;
  limits.max_body_bytes = 100;
  const AdmissionDecision d =
      Run(Head("POST", "/v1/responses", {{"Content-Length", "101"}}), limits);
  CHECK(d.response.status == 413);
  CHECK(d.response.body.find("at most 100") != std::string::npos);
  CHECK(Run(Head("POST", "/v1/responses", {{"Content-Length", "100"}}), limits).admitted);
}

TEST_CASE("admission: a route's literal prefix is what every path it matches starts with",
          "[admission]") {
  using smiled::server::LiteralPrefix;
  const std::vector<std::pair<std::string, std::string>> table = {
      {"/healthz", "/healthz"},
      {"/v1/faces/([^/]+)", "/v1/faces/"},
      {"/a?b", "/"},
      {"/ab*", "/a"},
      {"/ab+", "/a"},
      {"/ab{2}", "/a"},
      {"a|b", ""},
      {"/v1/(a|b)", ""},
      {"/x\\.y", "/x"},
      {"^/z", ""},
      {"", ""},
      {"/v1/rigs/([^/]+)/smiles", "/v1/rigs/"},
      {"/v1/models?", "/v1/model"}};
  const std::vector<std::string> paths = {
      "/healthz",  "/",          "/b",       "/ab",          "/abb",
      "/a",        "a",          "b",        "/x.y",         "/v1/a",
      "/v1/b",     "/z",         "",         "/v1/faces/f1", "/v1/rigs/r/smiles",
      "/v1/model", "/v1/models", "/healthz/"};
  for (const auto& [pattern, prefix] : table) {
    INFO(pattern);
    CHECK(LiteralPrefix(pattern) == prefix);
    // The oracle: the regex itself never matches a path without the prefix.
    const std::regex re(pattern, std::regex::ECMAScript);
    for (const std::string& path : paths) {
      INFO(path);
      if (std::regex_match(path, re)) CHECK(path.rfind(LiteralPrefix(pattern), 0) == 0);
    }
  }
}
