// server/http/access_log.h — what the edge records after every response: the request
// metrics and one access-log line (text or JSON, per CurrentLogFormat()).
//
// Label values are bounded whatever clients send: the method label is one of GET, HEAD,
// POST, PUT, PATCH, DELETE, OPTIONS or "other"; the route label is a registered route's
// metric name or "unmatched"; the status is a number in 100..599. So junk request lines
// (`T1X /healthz HTTP/1.1`, a 0xFF byte, ...) never add series.
//
// Log lines never carry raw client bytes: the text line escapes control characters,
// quotes, backslashes and invalid UTF-8 as \xNN; the JSON line is JSON-escaped with
// invalid UTF-8 replaced by U+FFFD.
#ifndef SMILED_SERVER_HTTP_ACCESS_LOG_H_
#define SMILED_SERVER_HTTP_ACCESS_LOG_H_

#include <cstddef>
#include <string>
#include <string_view>

namespace smiled::server {

class Metrics;

struct AccessRecord {
  std::string request_id;
  std::string method;  // as received (may be junk, or empty if the line did not parse)
  std::string path;    // as received
  std::string route;   // the route's metric name, or "unmatched"
  int status = 0;
  double seconds = 0.0;
  std::size_t bytes = 0;
  std::string remote_addr;
};

// The route label for a request that matched no route.
inline constexpr std::string_view kUnmatchedRoute = "unmatched";

// `method` if it is a method smiled serves, else "other".
std::string_view MethodLabel(std::string_view method);

// Increments smiled_http_requests_total{route,method,status} and observes
// smiled_http_request_duration_seconds{route,method}.
void RecordRequestMetrics(Metrics& metrics, const AccessRecord& r);

// The two log-line formats (pure; WriteAccessLog picks one).
std::string FormatAccessText(const AccessRecord& r);
std::string FormatAccessJson(const AccessRecord& r);

// Logs `r` at info level on the "access" logger, if that level is enabled.
void WriteAccessLog(const AccessRecord& r);

// Text-log safe: bytes < 0x20, 0x7f, '"', '\\' and bytes of invalid UTF-8 become \xNN.
std::string EscapeForLog(std::string_view s);

}  // namespace smiled::server

#endif  // SMILED_SERVER_HTTP_ACCESS_LOG_H_
