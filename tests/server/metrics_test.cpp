// tests/server/metrics_test.cpp — the Prometheus registry and its text format; the edge's
// request metrics; log configuration.
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <arpa/inet.h>

#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <httplib.h>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "server/http/http_server.h"
#include "server/http/logging.h"
#include "server/http/utf8_text.h"
#include "server/metrics/metrics.h"

namespace {

using smiled::server::Metrics;
using namespace std::chrono_literals;

// Checks every line against the 0.0.4 grammar (HELP/TYPE comments and samples) and that
// each sample belongs to the family last declared by TYPE.
void CheckExposition(const std::string& text) {
  static const std::regex help(R"(# HELP [a-zA-Z_:][a-zA-Z0-9_:]* .*)");
  static const std::regex type(R"(# TYPE ([a-zA-Z_:][a-zA-Z0-9_:]*) (counter|gauge|histogram))");
  static const std::regex sample(
      R"(([a-zA-Z_:][a-zA-Z0-9_:]*)(\{([a-zA-Z_][a-zA-Z0-9_]*="([^"\\]|\\.)*",?)*\})? )"
      R"((NaN|[+-]Inf|-?[0-9.eE+-]+))");
  std::istringstream in(text);
  std::string line;
  std::string family;
  std::string family_type;
  REQUIRE(!text.empty());
  REQUIRE(text.back() == '\n');
  while (std::getline(in, line)) {
    INFO(line);
    std::smatch m;
    if (line.rfind("# HELP ", 0) == 0) {
      CHECK(std::regex_match(line, help));
    } else if (line.rfind("# TYPE ", 0) == 0) {
      REQUIRE(std::regex_match(line, m, type));
      family = m[1];
      family_type = m[2];
    } else {
      REQUIRE(std::regex_match(line, m, sample));
      const std::string name = m[1];
      if (family_type == "histogram") {
        CHECK((name == family + "_bucket" || name == family + "_sum" || name == family + "_count"));
      } else {
        CHECK(name == family);
      }
    }
  }
}

// Sends `bytes` on a fresh connection and reads until the server closes it (the edge
// records a request before it closes, so metrics are up to date afterwards).
std::string RawExchange(int port, const std::string& bytes) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  REQUIRE(fd >= 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<std::uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  REQUIRE(::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0);
  timeval tv{5, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  (void)::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
  std::string out;
  char buf[4096];
  for (ssize_t n; (n = ::recv(fd, buf, sizeof(buf), 0)) > 0;) out.append(buf, n);
  ::close(fd);
  return out;
}

// The number of sample lines of `family` in an exposition text.
std::size_t SeriesCount(const std::string& text, const std::string& family) {
  std::size_t n = 0;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind(family + "{", 0) == 0 || line.rfind(family + " ", 0) == 0) ++n;
  }
  return n;
}

}  // namespace

TEST_CASE("metrics: counters, gauges and histograms render as text format 0.0.4", "[metrics]") {
  Metrics m;
  auto& accepted =
      m.GetCounter("smiled_ingest_responses_total", "Responses stored", {{"result", "accepted"}});
  accepted.Inc();
  accepted.Inc(2);
  accepted.Inc(-5);  // ignored
  m.GetCounter("smiled_ingest_responses_total", "ignored help", {{"result", "duplicate"}}).Inc();
  CHECK(&m.GetCounter("smiled_ingest_responses_total", "", {{"result", "accepted"}}) == &accepted);
  m.GetGauge("smiled_model_version", "Published model version").Set(7);
  auto& h =
      m.GetHistogram("smiled_retrain_duration_seconds", "Retrain wall time", {}, {0.1, 1, 10});
  h.Observe(0.05);
  h.Observe(0.5);
  h.Observe(1);  // le is inclusive
  h.Observe(100);
  int rigs = 3;
  m.SetGaugeCallback("smiled_rigs_cached", "Rigs in the cache", {},
                     [&rigs] { return static_cast<double>(rigs); });
  m.GetGauge("weird", "Help with \\ and\nnewline", {{"path", "a\"b\\c\nd"}}).Set(-1.5);

  const std::string text = m.Render();
  CheckExposition(text);
  CHECK(text.find("# HELP smiled_ingest_responses_total Responses stored\n"
                  "# TYPE smiled_ingest_responses_total counter\n") != std::string::npos);
  CHECK(text.find("smiled_ingest_responses_total{result=\"accepted\"} 3\n") != std::string::npos);
  CHECK(text.find("smiled_ingest_responses_total{result=\"duplicate\"} 1\n") != std::string::npos);
  CHECK(text.find("# TYPE smiled_model_version gauge\nsmiled_model_version 7\n") !=
        std::string::npos);
  CHECK(text.find("# TYPE smiled_retrain_duration_seconds histogram\n") != std::string::npos);
  CHECK(text.find("smiled_retrain_duration_seconds_bucket{le=\"0.1\"} 1\n"
                  "smiled_retrain_duration_seconds_bucket{le=\"1\"} 3\n"
                  "smiled_retrain_duration_seconds_bucket{le=\"10\"} 3\n"
                  "smiled_retrain_duration_seconds_bucket{le=\"+Inf\"} 4\n"
                  "smiled_retrain_duration_seconds_sum 101.55\n"
                  "smiled_retrain_duration_seconds_count 4\n") != std::string::npos);
  CHECK(text.find("smiled_rigs_cached 3\n") != std::string::npos);
  rigs = 5;
  CHECK(m.Render().find("smiled_rigs_cached 5\n") != std::string::npos);
  CHECK(text.find("# HELP weird Help with \\\\ and\\nnewline\n") != std::string::npos);
  CHECK(text.find("weird{path=\"a\\\"b\\\\c\\nd\"} -1.5\n") != std::string::npos);
}

TEST_CASE("metrics: labels are order-independent; bad names are sanitised", "[metrics]") {
  Metrics m;
  auto& a = m.GetCounter("c_total", "h", {{"b", "2"}, {"a", "1"}});
  auto& b = m.GetCounter("c_total", "h", {{"a", "1"}, {"b", "2"}});
  CHECK(&a == &b);
  a.Inc();
  m.GetCounter("bad-name", "h", {{"bad label", "v"}}).Inc();
  // Same name, other type: a detached metric, the family is unchanged.
  m.GetGauge("c_total", "h").Set(99);
  const std::string text = m.Render();
  CheckExposition(text);
  CHECK(text.find("c_total{a=\"1\",b=\"2\"} 1\n") != std::string::npos);
  CHECK(text.find("bad_name{bad_label=\"v\"} 1\n") != std::string::npos);
  CHECK(text.find("99") == std::string::npos);
  CHECK(smiled::server::FormatMetricValue(1.0 / 0.0) == "+Inf");
  CHECK(smiled::server::FormatMetricValue(0.25) == "0.25");
  CHECK(smiled::server::FormatMetricValue(1e21) == "1e+21");
}

TEST_CASE("metrics: concurrent updates are not lost", "[metrics]") {
  Metrics m;
  auto& c = m.GetCounter("n_total", "h");
  auto& h = m.GetHistogram("lat_seconds", "h");
  std::vector<std::thread> ts;
  for (int t = 0; t < 4; ++t) {
    ts.emplace_back([&] {
      for (int i = 0; i < 10000; ++i) {
        c.Inc();
        h.Observe(0.001);
        m.GetGauge("g", "h", {{"t", "x"}}).Inc();
      }
    });
  }
  for (auto& t : ts) t.join();
  CHECK(c.Value() == 40000);
  CHECK(h.Snap().count == 40000);
  CHECK(m.GetGauge("g", "h", {{"t", "x"}}).Value() == 40000);
}

TEST_CASE("metrics: the edge records requests and serves /metrics", "[metrics]") {
  spdlog::set_level(spdlog::level::warn);
  smiled::server::HttpServerOptions o;
  o.threads = 2;
  o.keep_alive_timeout_ms = 300ms;
  o.idle_interval = 20ms;
  o.access_log = false;
  auto metrics = std::make_shared<Metrics>();
  smiled::server::HttpServer server(o, metrics);
  server.Route("GET", "/v1/faces/([^/]+)", smiled::server::PublicRoute("/v1/faces/{id}"),
               [](const smiled::server::HttpRequest&) {
                 return smiled::server::HttpResponse::Json(200, "{}");
               });
  server.ServeMetrics();
  REQUIRE(server.Bind("127.0.0.1", 0).ok());
  std::thread t([&] { (void)server.Listen(); });
  httplib::Client c("127.0.0.1", server.port());
  // One kept-alive connection: the edge records a request after writing its response, so
  // only requests on the same connection are ordered with respect to the metrics read.
  c.set_keep_alive(true);
  for (int i = 0; i < 3; ++i) REQUIRE(c.Get("/v1/faces/f00" + std::to_string(i)));
  REQUIRE(c.Get("/nope"));
  auto res = c.Get("/metrics");
  REQUIRE(res);
  CHECK(res->status == 200);
  CHECK(res->get_header_value("Content-Type").rfind("text/plain; version=0.0.4", 0) == 0);
  CheckExposition(res->body);
  CHECK(res->body.find("smiled_http_requests_total{method=\"GET\",route=\"/v1/faces/{id}\","
                       "status=\"200\"} 3\n") != std::string::npos);
  CHECK(res->body.find("smiled_http_requests_total{method=\"GET\",route=\"unmatched\","
                       "status=\"404\"} 1\n") != std::string::npos);
  CHECK(res->body.find("smiled_http_request_duration_seconds_count{method=\"GET\","
                       "route=\"/v1/faces/{id}\"} 3\n") != std::string::npos);
  CHECK(res->body.find("smiled_http_request_duration_seconds_bucket{method=\"GET\","
                       "route=\"/v1/faces/{id}\",le=\"+Inf\"} 3\n") != std::string::npos);
  CHECK(res->body.find("# TYPE smiled_http_busy_workers gauge") != std::string::npos);
  server.Stop();
  t.join();
}

TEST_CASE("logging: formats and levels are validated", "[metrics]") {
  using smiled::server::ConfigureLogging;
  CHECK(smiled::server::ParseLogFormat("json").value() == smiled::server::LogFormat::kJson);
  CHECK_FALSE(smiled::server::ParseLogFormat("xml").has_value());
  CHECK(ConfigureLogging("yaml", "info").code() == smiled::StatusCode::kInvalidArgument);
  CHECK(ConfigureLogging("text", "loud").code() == smiled::StatusCode::kInvalidArgument);
  REQUIRE(ConfigureLogging("json", "warn").ok());
  CHECK(smiled::server::CurrentLogFormat() == smiled::server::LogFormat::kJson);
  CHECK(smiled::server::AccessLogger()->name() == "access");
  REQUIRE(ConfigureLogging("text", "warn").ok());
  CHECK(smiled::server::CurrentLogFormat() == smiled::server::LogFormat::kText);
}

TEST_CASE("logging: the access log carries request id, route, status, latency, peer", "[metrics]") {
  REQUIRE(smiled::server::ConfigureLogging("json", "info").ok());
  std::ostringstream captured;
  auto sink = std::make_shared<spdlog::sinks::ostream_sink_mt>(captured);
  sink->set_pattern("%v");
  auto access = smiled::server::AccessLogger();
  access->sinks().push_back(sink);
  {
    smiled::server::HttpServerOptions o;
    o.threads = 1;
    o.idle_interval = 20ms;
    smiled::server::HttpServer server(o, nullptr);
    server.Route("GET", "/v1/faces/([^/]+)", smiled::server::PublicRoute("/v1/faces/{id}"),
                 [](const smiled::server::HttpRequest&) {
                   return smiled::server::HttpResponse::Json(200, "{}");
                 });
    REQUIRE(server.Bind("127.0.0.1", 0).ok());
    std::thread t([&] { (void)server.Listen(); });
    httplib::Client c("127.0.0.1", server.port());
    c.set_keep_alive(true);
    REQUIRE(c.Get("/v1/faces/f1", {{"X-Request-Id", "log-test-1"}}));
    REQUIRE(c.Get("/v1/faces/f1"));  // same connection: the first line is written by now
    server.Stop();
    t.join();
  }
  access->sinks().pop_back();
  REQUIRE(smiled::server::ConfigureLogging("text", "warn").ok());
  std::istringstream lines(captured.str());
  std::string first;
  REQUIRE(std::getline(lines, first));
  auto j = nlohmann::json::parse(first);  // in json mode the payload is an object
  CHECK(j["request_id"] == "log-test-1");
  CHECK(j["method"] == "GET");
  CHECK(j["route"] == "/v1/faces/{id}");
  CHECK(j["path"] == "/v1/faces/f1");
  CHECK(j["status"] == 200);
  CHECK(j["remote_addr"] == "127.0.0.1");
  CHECK(j["latency_ms"].get<double>() >= 0.0);
}

TEST_CASE("metrics: label values are escaped and always valid UTF-8", "[metrics]") {
  Metrics m;
  m.GetCounter("t_total", "help with \\ and\nnewline", {{"v", "a\\b\"c\nd"}}).Inc();
  m.GetCounter("t_total", "", {{"v", std::string("\xff\xfeok\xc0\xae")}}).Inc();
  const std::string text = m.Render();
  CheckExposition(text);
  CHECK(text.find("# HELP t_total help with \\\\ and\\nnewline\n") != std::string::npos);
  CHECK(text.find("t_total{v=\"a\\\\b\\\"c\\nd\"} 1\n") != std::string::npos);
  CHECK(smiled::server::IsValidUtf8(text));
  CHECK(text.find("ok") != std::string::npos);
}

TEST_CASE("metrics: junk request lines add no series and keep /metrics UTF-8", "[metrics]") {
  spdlog::set_level(spdlog::level::warn);
  smiled::server::HttpServerOptions o;
  o.threads = 2;
  o.keep_alive_timeout_ms = 300ms;
  o.idle_interval = 20ms;
  o.access_log = false;
  auto metrics = std::make_shared<Metrics>();
  smiled::server::HttpServer server(o, metrics);
  server.Route("GET", "/healthz", smiled::server::PublicRoute("/healthz"),
               [](const smiled::server::HttpRequest&) {
                 return smiled::server::HttpResponse::Json(200, "{}");
               });
  REQUIRE(server.Bind("127.0.0.1", 0).ok());
  std::thread t([&] { (void)server.Listen(); });
  // Every kind of junk once, so that each (route, method, status) it can reach exists.
  auto junk = [&](int i) {
    const std::string n = std::to_string(i);
    RawExchange(server.port(),
                "T" + n + "X /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
    RawExchange(server.port(),
                "\xff" + n + " /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
    RawExchange(server.port(),
                "G\x1b[31m" + n + " /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
    RawExchange(server.port(),
                "BREW" + n + " /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
    RawExchange(server.port(),
                "GET /nope" + n + " HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
    RawExchange(server.port(), "GET /healthz HTTP/1.1\r\nConnection: close\r\n\r\n");
  };
  junk(0);
  const std::string before = metrics->Render();
  for (int i = 1; i <= 40; ++i) junk(i);
  const std::string after = metrics->Render();
  server.Stop();
  t.join();
  CHECK(SeriesCount(after, "smiled_http_requests_total") ==
        SeriesCount(before, "smiled_http_requests_total"));
  CHECK(SeriesCount(after, "smiled_http_request_duration_seconds_count") ==
        SeriesCount(before, "smiled_http_request_duration_seconds_count"));
  CHECK(smiled::server::IsValidUtf8(after));
  CheckExposition(after);
  CHECK(after.find("method=\"other\"") != std::string::npos);
  CHECK(after.find("T1X") == std::string::npos);
  CHECK(after.find("BREW") == std::string::npos);
  CHECK(after.find("/nope") == std::string::npos);
}
