// tests/server/auth_test.cpp — bearer tokens, roles, open mode and the bind rule.
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <string>
#include <thread>

#include <httplib.h>
#include <spdlog/spdlog.h>
#include <catch2/catch.hpp>

#include "server/http/auth.h"
#include "server/http/http_server.h"
#include "server/metrics/metrics.h"

namespace {

using smiled::server::Authorize;
using smiled::server::AuthOutcome;
using smiled::server::HttpRequest;
using smiled::server::HttpResponse;
using smiled::server::HttpServer;
using smiled::server::HttpServerOptions;
using smiled::server::Role;
using smiled::server::TokenStore;
using namespace std::chrono_literals;

constexpr const char* kAdmin = "admin-0123456789abcdef";
constexpr const char* kIngest = "ingest-0123456789abcdef";
constexpr const char* kClient = "client-0123456789abcdef";

std::shared_ptr<TokenStore> Tokens() {
  auto t = std::make_shared<TokenStore>();
  REQUIRE(
      t->AddFromSpec(std::string("admin:") + kAdmin + ", ingest:" + kIngest + ",client:" + kClient)
          .ok());
  return t;
}

HttpServerOptions Opts() {
  HttpServerOptions o;
  o.threads = 2;
  o.keep_alive_timeout_ms = 300ms;
  o.read_timeout_ms = 1000ms;
  o.idle_interval = 20ms;
  o.access_log = false;
  return o;
}

struct AuthServer {
  explicit AuthServer(std::shared_ptr<TokenStore> tokens) : server(Opts(), nullptr) {
    spdlog::set_level(spdlog::level::warn);
    if (tokens) server.SetTokens(tokens);
    auto ok = [](const HttpRequest& r) {
      return HttpResponse::Json(200, "{\"role\":\"" + std::string(RoleName(r.role)) + "\"}");
    };
    server.Route("GET", "/public", smiled::server::PublicRoute(), ok);
    server.Route("GET", "/client", smiled::server::RoleRoute(Role::kClient), ok);
    server.Route("POST", "/ingest", smiled::server::BodyRoute(Role::kIngest, 1024), ok);
    server.Route("DELETE", "/admin", smiled::server::RoleRoute(Role::kAdmin), ok);
    REQUIRE(server.Bind("127.0.0.1", 0).ok());
    thread = std::thread([this] { (void)server.Listen(); });
  }
  ~AuthServer() {
    server.Stop();
    thread.join();
  }
  int Status(const std::string& method, const std::string& path, const char* token,
             std::string* www = nullptr) {
    httplib::Client c("127.0.0.1", server.port());
    httplib::Headers h;
    if (token != nullptr) h.emplace("Authorization", std::string("Bearer ") + token);
    httplib::Result r = method == "GET"    ? c.Get(path.c_str(), h)
                        : method == "POST" ? c.Post(path.c_str(), h, "{}", "application/json")
                                           : c.Delete(path.c_str(), h);
    if (!r) return -1;
    if (www != nullptr) *www = r->get_header_value("WWW-Authenticate");
    return r->status;
  }
  HttpServer server;
  std::thread thread;
};

}  // namespace

TEST_CASE("auth: token specs, files and environment", "[auth]") {
  TokenStore t;
  CHECK(t.AddFromSpec("").ok());
  CHECK(t.empty());
  CHECK(t.AddFromSpec(" admin:tok1 , client:tok2,").ok());
  CHECK(t.size() == 2);
  CHECK(t.Lookup("tok1") == Role::kAdmin);
  CHECK(t.Lookup("tok2") == Role::kClient);
  CHECK_FALSE(t.Lookup("tok3").has_value());
  CHECK_FALSE(t.Lookup("").has_value());
  CHECK_FALSE(t.Lookup("tok").has_value());
  CHECK_FALSE(t.Lookup("tok11").has_value());

  TokenStore bad;
  smiled::Status s = bad.AddFromSpec("root:secret-value");
  CHECK(s.code() == smiled::StatusCode::kInvalidArgument);
  CHECK(s.message().find("root") != std::string::npos);
  s = bad.AddFromSpec("admin:has space");
  CHECK_FALSE(s.ok());
  CHECK(s.message().find("has space") == std::string::npos);  // never echoes the token
  CHECK_FALSE(bad.AddFromSpec("admin").ok());
  CHECK_FALSE(bad.AddFromSpec("admin:").ok());
  CHECK_FALSE(bad.AddFromSpec("admin:" + std::string(300, 'a')).ok());
  CHECK_FALSE(bad.AddFromSpec("admin:same,client:same").ok());

  const std::string path = "/tmp/smiled_auth_test_tokens.txt";
  {
    std::ofstream f(path);
    f << "# tokens\nadmin:file-admin-token  # trailing comment\n\ningest:file-ingest-token\n";
  }
  TokenStore ft;
  CHECK(ft.AddFromFile(path).ok());
  CHECK(ft.Lookup("file-ingest-token") == Role::kIngest);
  CHECK(ft.AddFromFile("/nonexistent/tokens").code() == smiled::StatusCode::kNotFound);

  ::setenv("SMILED_TOKENS", "client:env-client-token", 1);
  ::setenv("SMILED_TOKENS_FILE", path.c_str(), 1);
  TokenStore et;
  CHECK(et.AddFromEnvironment().ok());
  CHECK(et.size() == 3);
  CHECK(et.Lookup("env-client-token") == Role::kClient);
  ::unsetenv("SMILED_TOKENS");
  ::unsetenv("SMILED_TOKENS_FILE");
  std::remove(path.c_str());
}

TEST_CASE("auth: constant-time compare and role hierarchy", "[auth]") {
  using smiled::server::ConstantTimeEquals;
  CHECK(ConstantTimeEquals("abc", "abc"));
  CHECK_FALSE(ConstantTimeEquals("abc", "abd"));
  CHECK_FALSE(ConstantTimeEquals("abc", "abcd"));
  CHECK_FALSE(ConstantTimeEquals("", "a"));
  CHECK(ConstantTimeEquals("", ""));
  CHECK_FALSE(ConstantTimeEquals(std::string(300, 'a'), std::string(300, 'a')));

  using smiled::server::RoleSatisfies;
  CHECK(RoleSatisfies(Role::kAdmin, Role::kIngest));
  CHECK(RoleSatisfies(Role::kAdmin, Role::kClient));
  CHECK(RoleSatisfies(Role::kAdmin, Role::kAdmin));
  CHECK(RoleSatisfies(Role::kIngest, Role::kIngest));
  CHECK_FALSE(RoleSatisfies(Role::kIngest, Role::kClient));
  CHECK_FALSE(RoleSatisfies(Role::kClient, Role::kIngest));
  CHECK_FALSE(RoleSatisfies(Role::kClient, Role::kAdmin));
  CHECK(RoleSatisfies(Role::kNone, Role::kNone));

  auto t = Tokens();
  const std::string admin = std::string("Bearer ") + kAdmin;
  CHECK(Authorize(*t, std::nullopt, Role::kClient).outcome == AuthOutcome::kMissing);
  CHECK(Authorize(*t, "Basic abc", Role::kClient).outcome == AuthOutcome::kInvalid);
  CHECK(Authorize(*t, "Bearer nope", Role::kClient).outcome == AuthOutcome::kInvalid);
  CHECK(Authorize(*t, "bearer " + std::string(kClient), Role::kClient).outcome == AuthOutcome::kOk);
  CHECK(Authorize(*t, "Bearer " + std::string(kClient), Role::kAdmin).outcome ==
        AuthOutcome::kForbidden);
  CHECK(Authorize(*t, admin, Role::kIngest).role == Role::kAdmin);
  CHECK(Authorize(*t, std::nullopt, Role::kNone).outcome == AuthOutcome::kOk);
  TokenStore open;
  CHECK(Authorize(open, std::nullopt, Role::kAdmin).outcome == AuthOutcome::kOk);
}

TEST_CASE("auth: loopback detection and the bind rule", "[auth]") {
  using smiled::server::CheckBindSecurity;
  using smiled::server::IsLoopbackHost;
  CHECK(IsLoopbackHost("127.0.0.1"));
  CHECK(IsLoopbackHost("127.1.2.3"));
  CHECK(IsLoopbackHost("localhost"));
  CHECK(IsLoopbackHost("::1"));
  CHECK(IsLoopbackHost("[::1]"));
  CHECK(IsLoopbackHost("::ffff:127.0.0.1"));
  CHECK_FALSE(IsLoopbackHost("0.0.0.0"));
  CHECK_FALSE(IsLoopbackHost("::"));
  CHECK_FALSE(IsLoopbackHost(""));
  CHECK_FALSE(IsLoopbackHost("10.0.0.1"));
  CHECK_FALSE(IsLoopbackHost("example.com"));

  TokenStore none;
  CHECK(CheckBindSecurity("127.0.0.1", none).ok());
  const smiled::Status s = CheckBindSecurity("0.0.0.0", none);
  CHECK(s.code() == smiled::StatusCode::kFailedPrecondition);
  CHECK(s.message().find("0.0.0.0") != std::string::npos);
  CHECK(s.message().find("SMILED_TOKENS") != std::string::npos);
  CHECK(CheckBindSecurity("0.0.0.0", *Tokens()).ok());

  // The server itself refuses a public bind without tokens.
  HttpServer server(Opts(), nullptr);
  CHECK(server.Bind("0.0.0.0", 0).code() == smiled::StatusCode::kFailedPrecondition);
}

TEST_CASE("auth: 401 vs 403 vs ok over HTTP", "[auth]") {
  AuthServer srv(Tokens());
  std::string www;
  CHECK(srv.Status("GET", "/public", nullptr) == 200);
  CHECK(srv.Status("GET", "/public", "garbage") == 200);
  CHECK(srv.Status("GET", "/client", nullptr, &www) == 401);
  CHECK(www == "Bearer realm=\"smiled\"");
  CHECK(srv.Status("GET", "/client", "wrong-token", &www) == 401);
  CHECK(www.find("invalid_token") != std::string::npos);
  CHECK(srv.Status("GET", "/client", kClient) == 200);
  CHECK(srv.Status("GET", "/client", kIngest, &www) == 403);
  CHECK(www.find("insufficient_scope") != std::string::npos);
  CHECK(srv.Status("GET", "/client", kAdmin) == 200);
  CHECK(srv.Status("POST", "/ingest", kIngest) == 200);
  CHECK(srv.Status("POST", "/ingest", kClient) == 403);
  CHECK(srv.Status("POST", "/ingest", kAdmin) == 200);
  CHECK(srv.Status("POST", "/ingest", nullptr) == 401);
  CHECK(srv.Status("DELETE", "/admin", kAdmin) == 200);
  CHECK(srv.Status("DELETE", "/admin", kIngest) == 403);
  CHECK(srv.Status("DELETE", "/admin", kClient) == 403);
  // Unknown routes stay 404 whoever asks.
  CHECK(srv.Status("GET", "/nope", nullptr) == 404);

  httplib::Client c("127.0.0.1", srv.server.port());
  auto r = c.Get("/client", {{"Authorization", std::string("Bearer ") + kClient}});
  REQUIRE(r);
  CHECK(r->body == "{\"role\":\"client\"}");
  r = c.Get("/client");
  REQUIRE(r);
  CHECK(r->get_header_value("Content-Type") == "application/problem+json");
}

TEST_CASE("auth: open mode on loopback without tokens", "[auth]") {
  AuthServer srv(nullptr);
  CHECK(srv.Status("GET", "/client", nullptr) == 200);
  CHECK(srv.Status("POST", "/ingest", nullptr) == 200);
  CHECK(srv.Status("DELETE", "/admin", nullptr) == 200);
  CHECK(srv.Status("DELETE", "/admin", "anything") == 200);
}
