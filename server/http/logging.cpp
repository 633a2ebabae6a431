// server/http/logging.cpp — text / JSON-lines log formats (see logging.h).
#include "server/http/logging.h"

#include <atomic>
#include <chrono>
#include <ctime>
#include <mutex>
#include <string>

#include <fmt/format.h>
#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

namespace smiled::server {
namespace {

std::atomic<LogFormat> g_format{LogFormat::kText};
std::mutex g_mu;

std::string IsoTime(std::chrono::system_clock::time_point tp) {
  const auto secs = std::chrono::time_point_cast<std::chrono::seconds>(tp);
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(tp - secs).count();
  const std::time_t t = std::chrono::system_clock::to_time_t(secs);
  std::tm tm{};
  gmtime_r(&t, &tm);
  return fmt::format("{:04}-{:02}-{:02}T{:02}:{:02}:{:02}.{:03}Z", tm.tm_year + 1900, tm.tm_mon + 1,
                     tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, ms);
}

std::string JsonString(std::string_view s) {
  return nlohmann::json(std::string(s))
      .dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

class JsonFormatter final : public spdlog::formatter {
 public:
  void format(const spdlog::details::log_msg& msg, spdlog::memory_buf_t& dest) override {
    const std::string_view payload(msg.payload.data(), msg.payload.size());
    const std::string_view logger(msg.logger_name.data(), msg.logger_name.size());
    const auto lvl = spdlog::level::to_string_view(msg.level);
    std::string line = "{\"ts\":\"" + IsoTime(msg.time) +
                       "\",\"level\":" + JsonString(std::string_view(lvl.data(), lvl.size())) +
                       ",\"logger\":" + JsonString(logger.empty() ? "smiled" : logger);
    // Structured lines (the access log) are a JSON object already: splice their fields.
    if (payload.size() >= 2 && payload.front() == '{' && payload.back() == '}' &&
        logger == "access") {
      if (payload.size() > 2) {
        line += ',';
        line.append(payload.substr(1));
      } else {
        line += '}';
      }
    } else {
      line += ",\"msg\":" + JsonString(payload) + "}";
    }
    line += '\n';
    dest.append(line.data(), line.data() + line.size());
  }
  std::unique_ptr<spdlog::formatter> clone() const override {
    return std::make_unique<JsonFormatter>();
  }
};

std::unique_ptr<spdlog::formatter> MakeFormatter(LogFormat f) {
  if (f == LogFormat::kJson) return std::make_unique<JsonFormatter>();
  return std::make_unique<spdlog::pattern_formatter>("%Y-%m-%dT%H:%M:%S.%eZ %-5l [%n] %v",
                                                     spdlog::pattern_time_type::utc);
}

}  // namespace

Result<LogFormat> ParseLogFormat(std::string_view name) {
  if (name == "text") return LogFormat::kText;
  if (name == "json") return LogFormat::kJson;
  return Unexpected(Status::InvalidArgument(
      "unknown log format '" + std::string(name) + "' (text or json)", "log-format"));
}

LogFormat CurrentLogFormat() { return g_format.load(); }

Status ConfigureLogging(std::string_view format, std::string_view level) {
  auto f = ParseLogFormat(format);
  if (!f) return f.error();
  const auto lvl = spdlog::level::from_str(std::string(level));
  if (lvl == spdlog::level::off && level != "off") {
    return Status::InvalidArgument("unknown log level '" + std::string(level) +
                                       "' (trace, debug, info, warn, error, critical, off)",
                                   "log-level");
  }
  std::lock_guard<std::mutex> lock(g_mu);
  auto sink = std::make_shared<spdlog::sinks::stderr_color_sink_mt>(
      *f == LogFormat::kJson ? spdlog::color_mode::never : spdlog::color_mode::automatic);
  sink->set_formatter(MakeFormatter(*f));
  auto main_logger = std::make_shared<spdlog::logger>("smiled", sink);
  main_logger->set_level(lvl);
  main_logger->flush_on(spdlog::level::warn);
  spdlog::set_default_logger(main_logger);
  spdlog::drop("access");
  auto access = std::make_shared<spdlog::logger>("access", sink);
  access->set_level(lvl);
  spdlog::register_logger(access);
  g_format.store(*f);
  return Status::Ok();
}

std::shared_ptr<spdlog::logger> AccessLogger() {
  if (auto l = spdlog::get("access")) return l;
  std::lock_guard<std::mutex> lock(g_mu);
  if (auto l = spdlog::get("access")) return l;
  auto def = spdlog::default_logger();
  auto access =
      std::make_shared<spdlog::logger>("access", def->sinks().begin(), def->sinks().end());
  access->set_level(def->level());
  spdlog::register_logger(access);
  return access;
}

}  // namespace smiled::server
