// server/http/problem.h — RFC 9457 problem details, smiled's only error body:
//   {"type","title","status","detail","errors":[{"path","message"}]}
// Content-Type application/problem+json. Never carries a stack trace or internals.
#ifndef SMILED_SERVER_HTTP_PROBLEM_H_
#define SMILED_SERVER_HTTP_PROBLEM_H_

#include <string>
#include <string_view>
#include <vector>

#include "server/http/http.h"
#include "smiled/status.h"

namespace smiled::server {

inline constexpr std::string_view kProblemContentType = "application/problem+json";

struct FieldError {
  std::string path;  // JSON-pointer-like: "responses[3].quality", "query.level"
  std::string message;
};

// A problem+json response. `type` defaults to "about:blank"; an empty title becomes the
// status's reason phrase.
HttpResponse Problem(int status, std::string title, std::string detail,
                     std::vector<FieldError> errors = {}, std::string type = "about:blank");

// A replica's refusal of a call that needs the primary's database: 421, type
// urn:smiled:problem:replica-read-only, and a `primary` member with the primary's base URL
// (omitted when `primary` is empty), the same on every route that refuses.
HttpResponse ReplicaReadOnly(std::string detail, std::string_view primary);

// The HTTP status for a Status code: InvalidArgument 422, NotFound 404, AlreadyExists 409,
// FailedPrecondition 409 (or 503 where the route says so), OutOfRange 422,
// ResourceExhausted 413, Unavailable 503, Unimplemented 422, DataLoss/Internal 500.
int HttpStatusFor(StatusCode code);

// A problem+json response for a non-OK Status; its field (if any) becomes errors[0].path.
// For a 5xx the Status message is not shown (it may carry internals), except for 503,
// whose message is the reason to show ("no model published yet"); 503 adds Retry-After.
HttpResponse ProblemFromStatus(const Status& status);
// The same with an explicit HTTP status (e.g. FailedPrecondition answered as 503).
HttpResponse ProblemFromStatus(const Status& status, int http_status);

// The standard reason phrase of an HTTP status ("Not Found"), used as the default title.
std::string_view ReasonPhrase(int status);

// The serialised problem body (used by the edge where no HttpResponse is built).
std::string ProblemBody(int status, std::string_view title, std::string_view detail,
                        const std::vector<FieldError>& errors = {},
                        std::string_view type = "about:blank");

}  // namespace smiled::server

#endif  // SMILED_SERVER_HTTP_PROBLEM_H_
