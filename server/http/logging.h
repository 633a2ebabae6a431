// server/http/logging.h — process-wide log setup: `--log-format text|json`, `--log-level`.
//
// text: "2026-12-12T10:15:00.123Z info  [smiled] message"
// json: one object per line: {"ts","level","logger","msg"}; access-log lines carry their
//       fields at top level instead of "msg": {"ts","level","logger":"access",
//       "request_id","method","path","route","status","latency_ms","bytes","remote_addr"}.
// Logs go to stderr. The access log is the spdlog logger named "access" (AccessLogger()).
//
// Thread-safety: call ConfigureLogging once at start-up, before threads log.
#ifndef SMILED_SERVER_HTTP_LOGGING_H_
#define SMILED_SERVER_HTTP_LOGGING_H_

#include <memory>
#include <string_view>

#include "smiled/status.h"

namespace spdlog {
class logger;
}

namespace smiled::server {

enum class LogFormat { kText, kJson };

// "text" | "json".
Result<LogFormat> ParseLogFormat(std::string_view name);

// Installs the stderr sink with `format` on the default logger and the access logger, and
// sets the level ("trace", "debug", "info", "warn", "error", "critical", "off").
// Errors: unknown format or level (InvalidArgument, naming the value and the choices).
Status ConfigureLogging(std::string_view format, std::string_view level);

// The format in effect (kText until ConfigureLogging says otherwise).
LogFormat CurrentLogFormat();

// The access logger (created on first use with the current sinks).
std::shared_ptr<spdlog::logger> AccessLogger();

}  // namespace smiled::server

#endif  // SMILED_SERVER_HTTP_LOGGING_H_
