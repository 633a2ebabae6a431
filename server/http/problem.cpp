// server/http/problem.cpp — problem+json bodies (see problem.h).
#include "server/http/problem.h"

#include <utility>

#include <nlohmann/json.hpp>

namespace smiled::server {

std::string_view ReasonPhrase(int status) {
  switch (status) {
    case 400:
      return "Bad Request";
    case 401:
      return "Unauthorized";
    case 403:
      return "Forbidden";
    case 404:
      return "Not Found";
    case 405:
      return "Method Not Allowed";
    case 408:
      return "Request Timeout";
    case 409:
      return "Conflict";
    case 411:
      return "Length Required";
    case 413:
      return "Content Too Large";
    case 414:
      return "URI Too Long";
    case 415:
      return "Unsupported Media Type";
    case 416:
      return "Range Not Satisfiable";
    case 417:
      return "Expectation Failed";
    case 422:
      return "Unprocessable Content";
    case 429:
      return "Too Many Requests";
    case 431:
      return "Request Header Fields Too Large";
    case 500:
      return "Internal Server Error";
    case 501:
      return "Not Implemented";
    case 503:
      return "Service Unavailable";
    case 505:
      return "HTTP Version Not Supported";
    default:
      break;
  }
  if (status >= 500) return "Server Error";
  if (status >= 400) return "Client Error";
  return "OK";
}

std::string ProblemBody(int status, std::string_view title, std::string_view detail,
                        const std::vector<FieldError>& errors, std::string_view type) {
  nlohmann::json errs = nlohmann::json::array();
  for (const auto& e : errors) errs.push_back({{"path", e.path}, {"message", e.message}});
  nlohmann::json j = {{"type", type},
                      {"title", title},
                      {"status", status},
                      {"detail", detail},
                      {"errors", std::move(errs)}};
  // Replace invalid UTF-8 (e.g. an echoed client value) instead of throwing.
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

HttpResponse Problem(int status, std::string title, std::string detail,
                     std::vector<FieldError> errors, std::string type) {
  HttpResponse r;
  r.status = status;
  r.content_type = std::string(kProblemContentType);
  if (title.empty()) title = std::string(ReasonPhrase(status));
  r.body = ProblemBody(status, title, detail, errors, type);
  return r;
}

HttpResponse ReplicaReadOnly(std::string detail, std::string_view primary) {
  HttpResponse r = Problem(421, "Misdirected Request", std::move(detail), {},
                           "urn:smiled:problem:replica-read-only");
  if (primary.empty()) return r;
  nlohmann::json body = nlohmann::json::parse(r.body, nullptr, /*allow_exceptions=*/false);
  body["primary"] = primary;
  r.body = body.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  return r;
}

int HttpStatusFor(StatusCode code) {
  switch (code) {
    case StatusCode::kOk:
      return 200;
    case StatusCode::kInvalidArgument:
      return 422;
    case StatusCode::kNotFound:
      return 404;
    case StatusCode::kAlreadyExists:
      return 409;
    case StatusCode::kFailedPrecondition:
      return 409;
    case StatusCode::kOutOfRange:
      return 422;
    case StatusCode::kResourceExhausted:
      return 413;
    case StatusCode::kUnavailable:
      return 503;
    case StatusCode::kUnimplemented:
      return 422;
    case StatusCode::kDataLoss:
    case StatusCode::kInternal:
      return 500;
  }
  return 500;
}

HttpResponse ProblemFromStatus(const Status& status) {
  return ProblemFromStatus(status, HttpStatusFor(status.code()));
}

HttpResponse ProblemFromStatus(const Status& status, int http_status) {
  std::vector<FieldError> errors;
  // A 5xx never carries the internal message (it may name files, SQL, invariants).
  std::string detail = status.message();
  if (http_status >= 500 && http_status != 503) {
    detail = "the server could not complete the request";
  }
  if (!status.field().empty() && http_status < 500) {
    errors.push_back({status.field(), status.message()});
  }
  HttpResponse r = Problem(http_status, std::string(ReasonPhrase(http_status)), std::move(detail),
                           std::move(errors));
  if (http_status == 503) r.headers.emplace_back("Retry-After", "1");
  return r;
}

}  // namespace smiled::server
