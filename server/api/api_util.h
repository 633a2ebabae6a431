// server/api/api_util.h — the parsing shared by the API's handlers: strict JSON bodies,
// strict query parameters, JSON answers. Handlers turn every failure into a 4xx
// problem+json naming the field (DESIGN §6); nothing here throws.
#ifndef SMILED_SERVER_API_API_UTIL_H_
#define SMILED_SERVER_API_API_UTIL_H_

#include <cstdint>
#include <functional>
#include <initializer_list>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>
#include <tl/expected.hpp>

#include "server/http/http.h"
#include "server/http/problem.h"
#include "smiled/status.h"

namespace smiled::server {

// A value, or the error response to send.
template <typename T>
using Parsed = tl::expected<T, HttpResponse>;

inline tl::unexpected<HttpResponse> Fail(HttpResponse response) {
  return tl::unexpected<HttpResponse>(std::move(response));
}

// 200 (or `status`) application/json.
HttpResponse JsonReply(int status, const nlohmann::json& body);
// The text JsonReply sends for `body` (compact; invalid UTF-8 replaced).
std::string JsonText(const nlohmann::json& body);

// The request body as a JSON object: 415 unless Content-Type is application/json (or
// +json), 400 for malformed JSON (with the byte offset), 422 when it is not an object.
// Nesting deeper than 64 levels is a 400 (no stack exhaustion on hostile input).
Parsed<nlohmann::json> ParseJsonObject(const HttpRequest& request);

// 422 for any query parameter not in `allowed` or given more than once (field
// "query.<name>"), with equal values too: repeats are counted in the raw query text
// (HttpRequest::query_text), since the parsed `query` drops a pair repeated verbatim.
Status CheckQuery(const HttpRequest& request, std::initializer_list<std::string_view> allowed);

// The names of the raw query `text` ("a=1&b&a=2" -> a, b, a), percent-decoded, '+' as a
// space, in order, repeats kept; empty segments skipped.
std::vector<std::string> QueryNames(std::string_view text);

// The contract's ModelVersion maximum (proto/openapi.json: 1..2147483647).
inline constexpr std::int64_t kMaxModelVersion = 2147483647;
// A model version as the path (/v1/model/versions/{v}) or the query (?model_version=) gives
// it: decimal digits only, in [1, kMaxModelVersion]. The one parser of both forms, so that
// they agree. Errors: InvalidArgument naming `field`.
Result<std::int64_t> ParseModelVersion(std::string_view text, const std::string& field);
// ?model_version= through ParseModelVersion: absent -> nullopt.
Result<std::optional<std::int64_t>> QueryModelVersion(const HttpRequest& request);

// Strict query parameters: absent → nullopt; present but malformed or out of range →
// InvalidArgument naming "query.<name>".
Result<std::optional<std::int64_t>> QueryInt(const HttpRequest& request, std::string_view name,
                                             std::int64_t min, std::int64_t max);
Result<std::optional<std::uint64_t>> QueryUint64(const HttpRequest& request, std::string_view name);
Result<std::optional<double>> QueryDouble(const HttpRequest& request, std::string_view name,
                                          double min, double max, bool min_exclusive = false);
Result<std::optional<std::string>> QueryString(const HttpRequest& request, std::string_view name,
                                               std::size_t max_length);

// 422 naming `prefix.key` for the first member of `object` not in `allowed`.
Status CheckFields(const nlohmann::json& object, const std::string& prefix,
                   std::initializer_list<std::string_view> allowed);

// "a.b" / "a[3]" / "b" field paths.
std::string Join(const std::string& prefix, std::string_view name);
std::string Index(const std::string& prefix, std::size_t i);

// 422 problem+json listing `errors`.
HttpResponse ValidationProblem(std::string detail, std::vector<FieldError> errors);
// `problem` (a problem+json response) with extension members added to its body
// ("params", "levels", "training"; RFC 9457 §3.2). Members already present are replaced.
HttpResponse WithProblemMembers(HttpResponse problem, const nlohmann::json& members);

// Chooses the seed of a request that gives none; every value must be below 2^53 (exact in
// JavaScript). Called from any handler thread at once, so it must be thread-safe. Injected
// through ApiContext::seeds (app.cpp wires RandomSeedSource(); tests a fixed sequence).
using SeedSource = std::function<std::uint64_t()>;

// Seeds from a std::mt19937_64 seeded once from std::random_device, guarded by its own
// mutex (each call of RandomSeedSource() makes an independent source).
SeedSource RandomSeedSource();
// The low 53 bits of `value`: what a source must return.
inline std::uint64_t SeedBits(std::uint64_t value) {
  return value & ((std::uint64_t{1} << 53) - 1);
}

}  // namespace smiled::server

#endif  // SMILED_SERVER_API_API_UTIL_H_
