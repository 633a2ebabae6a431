// server/api/api_util.h — the parsing shared by the API's handlers: strict JSON bodies,
// strict query parameters, JSON answers. Handlers turn every failure into a 4xx
// problem+json naming the field (DESIGN §6); nothing here throws.
#ifndef SMILED_SERVER_API_API_UTIL_H_
#define SMILED_SERVER_API_API_UTIL_H_

#include <cstdint>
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

// The request body as a JSON object: 415 unless Content-Type is application/json (or
// +json), 400 for malformed JSON (with the byte offset), 422 when it is not an object.
// Nesting deeper than 64 levels is a 400 (no stack exhaustion on hostile input).
Parsed<nlohmann::json> ParseJsonObject(const HttpRequest& request);

// 422 for any query parameter not in `allowed` or given twice (field "query.<name>").
Status CheckQuery(const HttpRequest& request, std::initializer_list<std::string_view> allowed);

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

// A random seed below 2^53 (exact in JavaScript), for requests that give none.
std::uint64_t FreshSeed();

}  // namespace smiled::server

#endif  // SMILED_SERVER_API_API_UTIL_H_
