// smiled/status.h — the one error vocabulary of smiled, from core to storage to routes.
//
// A Status is either OK or a code with a human-readable message and, optionally, the
// path of the input field it concerns ("targets[2].lip_corner_angle"), so the HTTP edge
// can name the field in a problem+json answer. Result<T> is a value or a non-OK Status.
//
// Thread-safety: plain values; safe to copy between threads.
#ifndef SMILED_STATUS_H_
#define SMILED_STATUS_H_

#include <string>
#include <string_view>
#include <utility>

#include <tl/expected.hpp>

namespace smiled {

enum class StatusCode {
  kOk = 0,
  kInvalidArgument,     // the caller's input is malformed or out of range
  kNotFound,            // a named thing does not exist
  kAlreadyExists,       // a conflicting thing exists (e.g. same id, other content)
  kFailedPrecondition,  // valid input, but the state does not allow it (no model yet)
  kOutOfRange,          // a numeric result is undefined or infinite for this input
  kResourceExhausted,   // a limit was hit (queue full, too many items)
  kUnavailable,         // transient: try again later (storage busy, disk full)
  kDataLoss,            // stored data is corrupt or foreign
  kUnimplemented,       // the input uses a feature smiled does not support
  kInternal,            // a bug: an invariant did not hold
};

std::string_view StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;  // OK
  Status(StatusCode code, std::string message, std::string field = {})
      : code_(code), message_(std::move(message)), field_(std::move(field)) {}

  static Status Ok() { return {}; }
  static Status InvalidArgument(std::string msg, std::string field = {}) {
    return {StatusCode::kInvalidArgument, std::move(msg), std::move(field)};
  }
  static Status NotFound(std::string msg, std::string field = {}) {
    return {StatusCode::kNotFound, std::move(msg), std::move(field)};
  }
  static Status AlreadyExists(std::string msg, std::string field = {}) {
    return {StatusCode::kAlreadyExists, std::move(msg), std::move(field)};
  }
  static Status FailedPrecondition(std::string msg) {
    return {StatusCode::kFailedPrecondition, std::move(msg)};
  }
  static Status OutOfRange(std::string msg, std::string field = {}) {
    return {StatusCode::kOutOfRange, std::move(msg), std::move(field)};
  }
  static Status ResourceExhausted(std::string msg) {
    return {StatusCode::kResourceExhausted, std::move(msg)};
  }
  static Status Unavailable(std::string msg) { return {StatusCode::kUnavailable, std::move(msg)}; }
  static Status DataLoss(std::string msg) { return {StatusCode::kDataLoss, std::move(msg)}; }
  static Status Unimplemented(std::string msg, std::string field = {}) {
    return {StatusCode::kUnimplemented, std::move(msg), std::move(field)};
  }
  static Status Internal(std::string msg) { return {StatusCode::kInternal, std::move(msg)}; }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // The input field this status is about, as a JSON-pointer-like path; may be empty.
  const std::string& field() const { return field_; }

  // Returns a copy whose field is `prefix` joined with this field ("rig" + "neutral"
  // -> "rig.neutral"); used when a nested parser's error is reported by its caller.
  Status WithFieldPrefix(std::string_view prefix) const;

  // "INVALID_ARGUMENT: targets[2].dental_show: must be finite"
  std::string ToString() const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
  std::string field_;
};

// A value or the reason there is none. Use `return Unexpected(status)` for errors.
template <typename T>
using Result = tl::expected<T, Status>;

inline tl::unexpected<Status> Unexpected(Status status) {
  return tl::unexpected<Status>(std::move(status));
}

}  // namespace smiled

#endif  // SMILED_STATUS_H_
