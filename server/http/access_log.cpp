// server/http/access_log.cpp — request metrics and access-log lines (see access_log.h).
#include "server/http/access_log.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "server/http/logging.h"
#include "server/http/utf8_text.h"
#include "server/metrics/metrics.h"

namespace smiled::server {

std::string_view MethodLabel(std::string_view method) {
  for (std::string_view known : {"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"}) {
    if (method == known) return known;
  }
  return "other";
}

void RecordRequestMetrics(Metrics& metrics, const AccessRecord& r) {
  const std::string method(MethodLabel(r.method));
  metrics
      .GetCounter("smiled_http_requests_total", "HTTP requests by route, method and status",
                  {{"route", r.route}, {"method", method}, {"status", std::to_string(r.status)}})
      .Inc();
  metrics
      .GetHistogram("smiled_http_request_duration_seconds",
                    "HTTP request latency (first byte in to last byte out) by route and method",
                    {{"route", r.route}, {"method", method}})
      .Observe(r.seconds);
}

namespace {

// s[i] starts a C1 control (U+0080..U+009F, UTF-8 C2 80..C2 9F): an 8-bit CSI (U+009B)
// drives a terminal as ESC [ does.
bool IsC1At(std::string_view s, std::size_t i) {
  return static_cast<unsigned char>(s[i]) == 0xc2 && i + 1 < s.size() &&
         static_cast<unsigned char>(s[i + 1]) >= 0x80 &&
         static_cast<unsigned char>(s[i + 1]) <= 0x9f;
}

}  // namespace

std::string EscapeForLog(std::string_view s) {
  const bool utf8 = IsValidUtf8(s);
  std::string out;
  out.reserve(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    const auto u = static_cast<unsigned char>(c);
    if (utf8 && IsC1At(s, i)) {
      out += fmt::format("\\xc2\\x{:02x}", static_cast<unsigned char>(s[++i]));
    } else if (u < 0x20 || u == 0x7f || c == '"' || c == '\\' || (u >= 0x80 && !utf8)) {
      out += fmt::format("\\x{:02x}", u);
    } else {
      out += c;
    }
  }
  return out;
}

namespace {
std::string LoggedMethod(const std::string& method) {
  return method.empty() ? std::string("INVALID") : method;
}
}  // namespace

std::string FormatAccessText(const AccessRecord& r) {
  return fmt::format(
      "{} {} route={} status={} latency_ms={:.3f} bytes={} remote_addr={} request_id={}",
      EscapeForLog(LoggedMethod(r.method)), EscapeForLog(r.path), EscapeForLog(r.route), r.status,
      r.seconds * 1000.0, r.bytes, EscapeForLog(r.remote_addr), EscapeForLog(r.request_id));
}

std::string FormatAccessJson(const AccessRecord& r) {
  const nlohmann::json j = {{"request_id", r.request_id},
                            {"method", LoggedMethod(r.method)},
                            {"path", r.path},
                            {"route", r.route},
                            {"status", r.status},
                            {"latency_ms", r.seconds * 1000.0},
                            {"bytes", r.bytes},
                            {"remote_addr", r.remote_addr}};
  // The dump escapes C0 controls; C1 controls (only ever inside strings) become \u0080..
  const std::string dumped = j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  std::string out;
  out.reserve(dumped.size());
  for (std::size_t i = 0; i < dumped.size(); ++i) {
    if (IsC1At(dumped, i)) {
      out += fmt::format("\\u{:04x}", static_cast<unsigned char>(dumped[++i]));
    } else {
      out += dumped[i];
    }
  }
  return out;
}

void WriteAccessLog(const AccessRecord& r) {
  auto logger = AccessLogger();
  if (!logger->should_log(spdlog::level::info)) return;
  logger->info(CurrentLogFormat() == LogFormat::kJson ? FormatAccessJson(r) : FormatAccessText(r));
}

}  // namespace smiled::server
