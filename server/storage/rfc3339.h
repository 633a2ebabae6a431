// server/storage/rfc3339.h — RFC 3339 date-times: parsing with calendar checks, formatting,
// and comparison by instant (DESIGN §6: a response's created_at).
//
// Usage:
//   auto t = ParseRfc3339("2026-12-12T11:15:00+01:00");   // ok
//   ParseRfc3339("2026-02-30T00:00:00Z");                  // kInvalidArgument: no such day
//   SameInstant("2026-12-12T11:15:00+01:00", "2026-12-12T10:15:00Z");  // true
//   FormatRfc3339(std::chrono::system_clock::now());       // "2026-12-12T10:15:00.123Z"
//
// The grammar is RFC 3339 §5.6 `date-time` (`T`/`t`, `Z`/`z` or ±HH:MM, any number of
// fraction digits). The calendar is Howard Hinnant's `date` (proleptic Gregorian): a day
// must exist in its month (no February 30, no February 29 outside leap years). A leap
// second (second 60) is accepted where RFC 3339 §5.7 allows it: at 23:59:60 UTC, i.e.
// after applying the offset.
//
// Thread-safety: free functions on values.
#ifndef SMILED_SERVER_STORAGE_RFC3339_H_
#define SMILED_SERVER_STORAGE_RFC3339_H_

#include <chrono>
#include <cstdint>
#include <string>
#include <string_view>

#include "smiled/status.h"

namespace smiled::server::storage {

// One instant, exactly as precise as its text: equal instants compare equal whatever
// their offset or trailing fraction zeros.
struct Rfc3339Instant {
  // Seconds since 1970-01-01T00:00:00Z (UTC, leap seconds not counted); a leap second
  // 23:59:60 counts as 23:59:59 with leap_second set, so it stays distinct from both
  // neighbours.
  std::int64_t unix_seconds = 0;
  bool leap_second = false;
  std::string fraction;  // the fraction's digits without trailing zeros ("" = whole second)
  friend bool operator==(const Rfc3339Instant&, const Rfc3339Instant&) = default;
};

// Parses `text`. Errors (kInvalidArgument, a message a person can act on, no field):
// not the RFC 3339 grammar, a field out of range (month 13, hour 24, offset 24:00), a day
// that does not exist (2026-02-30, 2026-04-31, 2100-02-29), a leap second not at 23:59 UTC.
Result<Rfc3339Instant> ParseRfc3339(std::string_view text);

// True if both parse and denote the same instant; for text that does not parse (a row
// stored before validation was strict), true only if the texts are equal.
bool SameInstant(std::string_view a, std::string_view b);

// RFC 3339 UTC with milliseconds: "2026-12-12T10:15:00.123Z".
std::string FormatRfc3339(std::chrono::system_clock::time_point t);

// RFC 3339 UTC in whole seconds: "2026-12-12T10:15:00Z".
std::string FormatRfc3339Seconds(std::int64_t unix_seconds);

}  // namespace smiled::server::storage

#endif  // SMILED_SERVER_STORAGE_RFC3339_H_
