#include "server/api/api_util.h"

#include <charconv>
#include <cmath>
#include <map>
#include <memory>
#include <mutex>
#include <random>

#include <fmt/format.h>

#include "server/web/web_routes.h"

namespace smiled::server {
namespace {

using nlohmann::json;

constexpr std::size_t kMaxDepth = 64;

// Rejects nesting deeper than kMaxDepth before nlohmann's recursive parser sees it.
bool TooDeep(std::string_view text) {
  std::size_t depth = 0;
  bool in_string = false, escaped = false;
  for (char c : text) {
    if (in_string) {
      if (escaped) {
        escaped = false;
      } else if (c == '\\') {
        escaped = true;
      } else if (c == '"') {
        in_string = false;
      }
      continue;
    }
    if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > kMaxDepth) return true;
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    }
  }
  return false;
}

}  // namespace

std::string JsonText(const json& body) {
  return body.dump(-1, ' ', false, json::error_handler_t::replace);
}

HttpResponse JsonReply(int status, const json& body) {
  return HttpResponse::Json(status, JsonText(body));
}

Parsed<json> ParseJsonObject(const HttpRequest& request) {
  const std::string type = request.Header("content-type").value_or("");
  const std::string media = type.substr(0, type.find(';'));
  const bool is_json = media == "application/json" ||
                       (media.size() > 5 && media.compare(media.size() - 5, 5, "+json") == 0);
  if (!is_json) {
    return Fail(Problem(415, "Unsupported Media Type",
                        "the body must be application/json (Content-Type was '" + type + "')",
                        {{"header.content-type", "must be application/json"}}));
  }
  if (TooDeep(request.body)) {
    return Fail(Problem(400, "Bad Request",
                        fmt::format("the JSON body nests deeper than {} levels", kMaxDepth)));
  }
  json j = json::parse(request.body, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    // Re-parse with exceptions for the position of the error (the body is bounded).
    std::string where;
    try {
      const json unused = json::parse(request.body);
      (void)unused;
    } catch (const json::parse_error& e) {
      where = fmt::format(" at byte {}", e.byte);
    } catch (const json::exception&) {
    }
    return Fail(Problem(400, "Bad Request", "the body is not valid JSON" + where));
  }
  if (!j.is_object()) {
    return Fail(ValidationProblem("the body must be a JSON object", {{"", "must be an object"}}));
  }
  return j;
}

namespace {

// One `name=value` pair of a raw query text: its decoded name, and whether its value holds a
// second unencoded '='.
struct RawQueryPair {
  std::string name;
  bool second_equals = false;
};

std::vector<RawQueryPair> RawQueryPairs(std::string_view text) {
  auto hex = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  };
  std::vector<RawQueryPair> pairs;
  while (!text.empty()) {
    const std::size_t amp = text.find('&');
    const std::string_view pair = text.substr(0, amp);
    text = amp == std::string_view::npos ? std::string_view() : text.substr(amp + 1);
    if (pair.empty()) continue;
    const std::size_t eq = pair.find('=');
    const std::string_view raw = pair.substr(0, eq);
    RawQueryPair out;
    out.second_equals =
        eq != std::string_view::npos && pair.find('=', eq + 1) != std::string_view::npos;
    for (std::size_t i = 0; i < raw.size(); ++i) {
      if (raw[i] == '+') {
        out.name += ' ';
      } else if (raw[i] == '%' && i + 2 < raw.size() && hex(raw[i + 1]) >= 0 &&
                 hex(raw[i + 2]) >= 0) {
        out.name += static_cast<char>(hex(raw[i + 1]) * 16 + hex(raw[i + 2]));
        i += 2;
      } else {
        out.name += raw[i];
      }
    }
    pairs.push_back(std::move(out));
  }
  return pairs;
}

}  // namespace

std::vector<std::string> QueryNames(std::string_view text) {
  std::vector<std::string> names;
  for (RawQueryPair& pair : RawQueryPairs(text)) names.push_back(std::move(pair.name));
  return names;
}

Status CheckQuery(const HttpRequest& request, std::initializer_list<std::string_view> allowed) {
  auto check = [&](const std::string& name, std::map<std::string, int>& seen) -> Status {
    bool known = false;
    for (std::string_view a : allowed) known = known || name == a;
    if (!known) return Status::InvalidArgument("is not a parameter of this route", "query." + name);
    if (++seen[name] > 1) {
      return Status::InvalidArgument("is given more than once", "query." + name);
    }
    return Status::Ok();
  };
  std::map<std::string, int> parsed, raw;
  for (const auto& [name, value] : request.query) {
    if (Status s = check(name, parsed); !s.ok()) return s;
  }
  for (const RawQueryPair& pair : RawQueryPairs(request.query_text)) {
    // cpp-httplib keeps what follows the LAST '=' of a pair as its value, so "fps=30;fps=60"
    // was fps = 60 and "count=2;seed=5" count = 5 (found by probing). A pair with a second
    // unencoded '=' is ambiguous: refuse it by name rather than guess.
    if (pair.second_equals) {
      return Status::InvalidArgument(
          "has a second '=' in its value: encode '=' as %3D (and ';' is not a separator: use "
          "'&')",
          "query." + pair.name);
    }
    if (Status s = check(pair.name, raw); !s.ok()) return s;
  }
  return Status::Ok();
}

Result<std::int64_t> ParseModelVersion(std::string_view text, const std::string& field) {
  std::int64_t v = 0;
  const bool digits = !text.empty() && text.find_first_not_of("0123456789") == std::string::npos;
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (!digits || ec != std::errc() || ptr != text.data() + text.size() || v < 1 ||
      v > kMaxModelVersion) {
    return Unexpected(Status::InvalidArgument(
        fmt::format("must be an integer in [1, {}]", kMaxModelVersion), field));
  }
  return v;
}

Result<std::optional<std::int64_t>> QueryModelVersion(const HttpRequest& request) {
  auto text = request.Query("model_version");
  if (!text) return std::optional<std::int64_t>();
  auto v = ParseModelVersion(*text, "query.model_version");
  if (!v) return Unexpected(v.error());
  return std::optional<std::int64_t>(*v);
}

Result<std::optional<std::int64_t>> QueryInt(const HttpRequest& request, std::string_view name,
                                             std::int64_t min, std::int64_t max) {
  auto text = request.Query(name);
  if (!text) return std::optional<std::int64_t>();
  const std::string field = "query." + std::string(name);
  std::int64_t v = 0;
  const char* end = text->data() + text->size();
  auto [ptr, ec] = std::from_chars(text->data(), end, v);
  if (text->empty() || ec != std::errc() || ptr != end) {
    return Unexpected(Status::InvalidArgument("must be an integer", field));
  }
  if (v < min || v > max) {
    return Unexpected(Status::InvalidArgument(fmt::format("must be in [{}, {}]", min, max), field));
  }
  return std::optional<std::int64_t>(v);
}

Result<std::optional<std::uint64_t>> QueryUint64(const HttpRequest& request,
                                                 std::string_view name) {
  auto text = request.Query(name);
  if (!text) return std::optional<std::uint64_t>();
  const std::string field = "query." + std::string(name);
  std::uint64_t v = 0;
  const char* end = text->data() + text->size();
  const bool digits = !text->empty() && text->find_first_not_of("0123456789") == std::string::npos;
  auto [ptr, ec] = std::from_chars(text->data(), end, v);
  if (!digits || ec != std::errc() || ptr != end) {
    return Unexpected(
        Status::InvalidArgument("must be an integer in [0, 18446744073709551615]", field));
  }
  return std::optional<std::uint64_t>(v);
}

Result<std::optional<double>> QueryDouble(const HttpRequest& request, std::string_view name,
                                          double min, double max, bool min_exclusive) {
  auto text = request.Query(name);
  if (!text) return std::optional<double>();
  const std::string field = "query." + std::string(name);
  auto v = ParseStrictDouble(*text);
  if (!v) return Unexpected(Status::InvalidArgument("must be a finite number", field));
  if ((min_exclusive ? *v <= min : *v < min) || *v > max) {
    return Unexpected(Status::InvalidArgument(
        fmt::format("must be in {}{}, {}]", min_exclusive ? "(" : "[", min, max), field));
  }
  return std::optional<double>(*v);
}

Result<std::optional<std::string>> QueryString(const HttpRequest& request, std::string_view name,
                                               std::size_t max_length) {
  auto text = request.Query(name);
  if (!text) return std::optional<std::string>();
  if (text->empty() || text->size() > max_length) {
    return Unexpected(Status::InvalidArgument(fmt::format("must be 1 to {} characters", max_length),
                                              "query." + std::string(name)));
  }
  return std::optional<std::string>(*text);
}

Status CheckFields(const json& object, const std::string& prefix,
                   std::initializer_list<std::string_view> allowed) {
  for (auto it = object.begin(); it != object.end(); ++it) {
    bool known = false;
    for (std::string_view a : allowed) known = known || it.key() == a;
    if (!known) return Status::InvalidArgument("is not a known field", Join(prefix, it.key()));
  }
  return Status::Ok();
}

std::string Join(const std::string& prefix, std::string_view name) {
  if (prefix.empty()) return std::string(name);
  return prefix + "." + std::string(name);
}

std::string Index(const std::string& prefix, std::size_t i) {
  return prefix + "[" + std::to_string(i) + "]";
}

HttpResponse ValidationProblem(std::string detail, std::vector<FieldError> errors) {
  return Problem(422, "Unprocessable Content", std::move(detail), std::move(errors));
}

HttpResponse WithProblemMembers(HttpResponse problem, const json& members) {
  json body = json::parse(problem.body, nullptr, /*allow_exceptions=*/false);
  if (!body.is_object() || !members.is_object()) return problem;
  for (auto it = members.begin(); it != members.end(); ++it) body[it.key()] = it.value();
  problem.body = body.dump(-1, ' ', false, json::error_handler_t::replace);
  return problem;
}

SeedSource RandomSeedSource() {
  struct Engine {
    std::mutex mu;
    std::mt19937_64 engine{std::random_device{}()};  // GUARDED_BY(mu)
  };
  auto state = std::make_shared<Engine>();
  return [state] {
    std::lock_guard<std::mutex> lock(state->mu);
    return SeedBits(state->engine());
  };
}

}  // namespace smiled::server
