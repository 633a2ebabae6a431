#include "server/storage/rfc3339.h"

#include <cctype>

#include <date/date.h>
#include <fmt/format.h>

namespace smiled::server::storage {

namespace {

// Reads n digits at s[at..at+n) into *out; false if any is not a digit or s is short.
bool Digits(std::string_view s, std::size_t at, std::size_t n, int* out) {
  if (at + n > s.size()) return false;
  int v = 0;
  for (std::size_t i = at; i < at + n; ++i) {
    if (std::isdigit(static_cast<unsigned char>(s[i])) == 0) return false;
    v = v * 10 + (s[i] - '0');
  }
  *out = v;
  return true;
}

Status Bad(std::string_view text, std::string_view why) {
  return Status::InvalidArgument(
      fmt::format("'{}' is not an RFC 3339 date-time: {}", text.substr(0, 64), why));
}

struct Fields {
  int year = 0, month = 0, day = 0, hour = 0, minute = 0, second = 0;
  std::string fraction;
  int offset_minutes = 0;  // local = UTC + offset
};

// The grammar of RFC 3339 §5.6 with each field's range; the calendar is checked later.
Status ParseFields(std::string_view s, Fields* f) {
  if (s.size() < 20 || s.size() > 64) return Bad(s, "expected YYYY-MM-DDTHH:MM:SS[.frac]Z");
  if (!Digits(s, 0, 4, &f->year) || s[4] != '-' || !Digits(s, 5, 2, &f->month) || s[7] != '-' ||
      !Digits(s, 8, 2, &f->day) || (s[10] != 'T' && s[10] != 't') || !Digits(s, 11, 2, &f->hour) ||
      s[13] != ':' || !Digits(s, 14, 2, &f->minute) || s[16] != ':' ||
      !Digits(s, 17, 2, &f->second)) {
    return Bad(s, "expected YYYY-MM-DDTHH:MM:SS[.frac](Z|+HH:MM|-HH:MM)");
  }
  if (f->month < 1 || f->month > 12) return Bad(s, "the month must be 01..12");
  if (f->day < 1 || f->day > 31) return Bad(s, "the day must be 01..31");
  if (f->hour > 23 || f->minute > 59 || f->second > 60) {
    return Bad(s, "the time must be 00:00:00..23:59:60");
  }
  std::size_t i = 19;
  if (i < s.size() && s[i] == '.') {
    const std::size_t start = ++i;
    while (i < s.size() && std::isdigit(static_cast<unsigned char>(s[i])) != 0) ++i;
    if (i == start) return Bad(s, "a '.' must be followed by digits");
    f->fraction = std::string(s.substr(start, i - start));
    while (!f->fraction.empty() && f->fraction.back() == '0') f->fraction.pop_back();
  }
  if (i < s.size() && (s[i] == 'Z' || s[i] == 'z') && i + 1 == s.size()) return Status::Ok();
  int oh = 0, om = 0;
  if (i + 6 == s.size() && (s[i] == '+' || s[i] == '-') && Digits(s, i + 1, 2, &oh) &&
      s[i + 3] == ':' && Digits(s, i + 4, 2, &om)) {
    if (oh > 23 || om > 59) return Bad(s, "the offset must be within ±23:59");
    f->offset_minutes = (s[i] == '-' ? -1 : 1) * (oh * 60 + om);
    return Status::Ok();
  }
  return Bad(s, "a time zone (Z or ±HH:MM) must end it");
}

}  // namespace

Result<Rfc3339Instant> ParseRfc3339(std::string_view text) {
  Fields f;
  if (Status st = ParseFields(text, &f); !st.ok()) return Unexpected(st);
  const date::year_month_day ymd{date::year{f.year}, date::month{static_cast<unsigned>(f.month)},
                                 date::day{static_cast<unsigned>(f.day)}};
  if (!ymd.ok()) {
    return Unexpected(
        Bad(text, fmt::format("{:04}-{:02} has no day {:02}", f.year, f.month, f.day)));
  }
  using std::chrono::hours, std::chrono::minutes, std::chrono::seconds;
  const bool leap = f.second == 60;
  const date::sys_seconds local =
      date::sys_days{ymd} + hours{f.hour} + minutes{f.minute} + seconds{leap ? 59 : f.second};
  const date::sys_seconds utc = local - minutes{f.offset_minutes};
  if (leap) {
    const auto time = date::hh_mm_ss<seconds>{utc - date::floor<date::days>(utc)};
    if (time.hours().count() != 23 || time.minutes().count() != 59) {
      return Unexpected(Bad(text, "a leap second (:60) can only be 23:59:60 UTC"));
    }
  }
  return Rfc3339Instant{utc.time_since_epoch().count(), leap, std::move(f.fraction)};
}

bool SameInstant(std::string_view a, std::string_view b) {
  auto ta = ParseRfc3339(a);
  auto tb = ParseRfc3339(b);
  if (!ta || !tb) return a == b;
  return *ta == *tb;
}

std::string FormatRfc3339(std::chrono::system_clock::time_point t) {
  return date::format("%FT%TZ", date::floor<std::chrono::milliseconds>(t));
}

std::string FormatRfc3339Seconds(std::int64_t unix_seconds) {
  return date::format("%FT%TZ", date::sys_seconds{std::chrono::seconds{unix_seconds}});
}

}  // namespace smiled::server::storage
