// tests/server/access_log_test.cpp — the access-log lines and the request metrics' label
// bounds (pure), plus the text line the edge writes for a junk request line.
#include "server/http/access_log.h"

#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <arpa/inet.h>

#include <algorithm>
#include <memory>
#include <sstream>
#include <string>
#include <thread>

#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "server/http/http_server.h"
#include "server/http/logging.h"
#include "server/http/utf8_text.h"
#include "server/metrics/metrics.h"

namespace {

using smiled::server::AccessRecord;
using namespace std::chrono_literals;

AccessRecord Junk() {
  AccessRecord r;
  r.request_id = "0123abcd";
  r.method = "G\x1b[31mT\x01";
  r.path = "/a\"b\\c\r\nd\x7f\xff";
  r.route = "unmatched";
  r.status = 400;
  r.seconds = 0.0015;
  r.bytes = 12;
  r.remote_addr = "127.0.0.1";
  return r;
}

bool HasControlBytes(const std::string& s) {
  for (char c : s) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u == 0x7f) return true;
  }
  return false;
}

}  // namespace

TEST_CASE("access log: the text line escapes what the client sent", "[access_log]") {
  const std::string line = smiled::server::FormatAccessText(Junk());
  CHECK_FALSE(HasControlBytes(line));
  CHECK(smiled::server::IsValidUtf8(line));
  CHECK(line ==
        "G\\x1b[31mT\\x01 /a\\x22b\\x5cc\\x0d\\x0ad\\x7f\\xff route=unmatched status=400 "
        "latency_ms=1.500 bytes=12 remote_addr=127.0.0.1 request_id=0123abcd");
  // Valid UTF-8 stays readable; an empty method (the line did not parse) is INVALID.
  AccessRecord r = Junk();
  r.method.clear();
  r.path = "/v1/faces/\xc3\xa9";
  CHECK(smiled::server::FormatAccessText(r).rfind("INVALID /v1/faces/\xc3\xa9 route=", 0) == 0);
}

TEST_CASE("access log: the JSON line is valid JSON and UTF-8", "[access_log]") {
  const std::string line = smiled::server::FormatAccessJson(Junk());
  CHECK(std::none_of(line.begin(), line.end(), [](char c) { return c >= 0 && c < 0x20; }));
  CHECK(smiled::server::IsValidUtf8(line));
  const auto j = nlohmann::json::parse(line);
  CHECK(j["method"] == "G\x1b[31mT\x01");
  CHECK(j["remote_addr"] == "127.0.0.1");
  CHECK(j["status"] == 400);
}

TEST_CASE("access log: C1 controls (an 8-bit CSI) are escaped in both forms", "[access_log]") {
  AccessRecord r = Junk();
  r.method = "G\xc2\x9bT";
  r.path =
      "/v1/faces/\xc2\x9b"
      "31m\xc2\x85x\xc2\xa0\xc3\xa9";  // CSI, NEL; NBSP and é stay
  const std::string text = smiled::server::FormatAccessText(r);
  CHECK(text.rfind("G\\xc2\\x9bT /v1/faces/\\xc2\\x9b31m\\xc2\\x85x\xc2\xa0\xc3\xa9 route=", 0) ==
        0);
  const std::string json = smiled::server::FormatAccessJson(r);
  CHECK(json.find("\xc2\x9b") == std::string::npos);
  CHECK(json.find("\xc2\x85") == std::string::npos);
  const auto j = nlohmann::json::parse(json);
  CHECK(j["method"] == "G\xc2\x9bT");
  CHECK(j["path"] == r.path);
}

TEST_CASE("access log: metric labels are bounded whatever the method", "[access_log]") {
  using smiled::server::MethodLabel;
  for (const char* m : {"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"}) {
    CHECK(MethodLabel(m) == m);
  }
  for (const char* m : {"T1X", "get", "BREW", "", "\xff", "PRI", "CONNECT", "TRACE"}) {
    CHECK(MethodLabel(m) == "other");
  }
  smiled::server::Metrics metrics;
  AccessRecord r = Junk();
  smiled::server::RecordRequestMetrics(metrics, r);
  const std::string once = metrics.Render();
  for (int i = 0; i < 200; ++i) {
    r.method = "T" + std::to_string(i) + "X";
    smiled::server::RecordRequestMetrics(metrics, r);
  }
  const std::string many = metrics.Render();
  CHECK(many.find("smiled_http_requests_total{method=\"other\",route=\"unmatched\",status=\"400\"} "
                  "201\n") != std::string::npos);
  CHECK(std::count(many.begin(), many.end(), '\n') == std::count(once.begin(), once.end(), '\n'));
}

TEST_CASE("access log: a junk request line is logged escaped, with the peer", "[access_log]") {
  REQUIRE(smiled::server::ConfigureLogging("text", "info").ok());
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
    REQUIRE(server.Bind("127.0.0.1", 0).ok());
    std::thread t([&] { (void)server.Listen(); });
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    REQUIRE(fd >= 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<std::uint16_t>(server.port()));
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    REQUIRE(::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0);
    timeval tv{5, 0};
    ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
    const std::string req = "\x1b[2J\x1b[31mX /healthz HTTP/1.1\r\nHost: x\r\n\r\n";
    (void)::send(fd, req.data(), req.size(), MSG_NOSIGNAL);
    char buf[4096];
    while (::recv(fd, buf, sizeof(buf), 0) > 0) {
    }
    ::close(fd);  // the server logged before it closed
    server.Stop();
    t.join();
  }
  access->sinks().pop_back();
  REQUIRE(smiled::server::ConfigureLogging("text", "warn").ok());
  const std::string log = captured.str();
  INFO(log);
  REQUIRE_FALSE(log.empty());
  CHECK_FALSE(HasControlBytes(log.substr(0, log.size() - 1)));  // but the final newline
  CHECK(log.find("\\x1b[2J") != std::string::npos);
  CHECK(log.find("status=400") != std::string::npos);
  CHECK(log.find("remote_addr=127.0.0.1 ") != std::string::npos);
}
