// Tests of server/storage/rfc3339: RFC 3339 parsing with calendar checks, comparison by
// instant, formatting (issue 14, item 8: impossible dates; replays by instant).
#include <chrono>
#include <string>

#include <catch2/catch.hpp>

#include "server/storage/rfc3339.h"

using namespace smiled::server::storage;

TEST_CASE("rfc3339: valid date-times parse", "[rfc3339]") {
  for (const char* ok :
       {"2026-12-12T10:15:00Z", "2026-12-12t10:15:00z", "2026-12-12T10:15:00.5Z",
        "2026-12-12T10:15:00.123456789012Z", "2026-12-12T11:15:00+01:00",
        "2026-12-12T05:15:00-05:00", "2024-02-29T00:00:00Z", "2000-02-29T00:00:00Z",
        "2026-04-30T12:00:00Z", "0001-01-01T00:00:00Z", "9999-12-31T23:59:59Z"}) {
    INFO(ok);
    CHECK(ParseRfc3339(ok));
  }
}

TEST_CASE("rfc3339: impossible dates are refused (issue 14)", "[rfc3339]") {
  for (const char* bad : {"2026-02-30T00:00:00Z", "2026-04-31T12:00:00Z", "2100-02-29T00:00:00Z",
                          "2026-02-29T00:00:00Z", "2026-06-31T00:00:00Z"}) {
    INFO(bad);
    auto t = ParseRfc3339(bad);
    REQUIRE_FALSE(t);
    CHECK(t.error().code() == smiled::StatusCode::kInvalidArgument);
    CHECK_THAT(t.error().message(), Catch::Contains("has no day"));
  }
}

TEST_CASE("rfc3339: grammar and field ranges", "[rfc3339]") {
  for (const char* bad :
       {"", "yesterday", "2026-12-12", "2026-12-12T10:15:00", "2026-12-12 10:15:00Z",
        "2026-13-01T00:00:00Z", "2026-00-01T00:00:00Z", "2026-12-00T00:00:00Z",
        "2026-12-32T00:00:00Z", "2026-12-12T24:00:00Z", "2026-12-12T10:60:00Z",
        "2026-12-12T10:15:61Z", "2026-12-12T10:15:00.Z", "2026-12-12T10:15:00+24:00",
        "2026-12-12T10:15:00+01:60", "2026-12-12T10:15:00+0100", "2026-12-12T10:15:00Zjunk",
        "+2026-12-12T10:15:00Z", "2026-1a-12T10:15:00Z"}) {
    INFO(bad);
    CHECK_FALSE(ParseRfc3339(bad));
  }
}

TEST_CASE("rfc3339: a leap second stays valid, at 23:59:60 UTC only", "[rfc3339]") {
  CHECK(ParseRfc3339("2016-12-31T23:59:60Z"));
  CHECK(ParseRfc3339("2016-12-31T23:59:60.5Z"));
  CHECK(ParseRfc3339("2017-01-01T00:59:60+01:00"));  // 23:59:60 UTC
  CHECK(ParseRfc3339("2016-12-31T15:59:60-08:00"));  // RFC 3339 §5.8's example
  CHECK_FALSE(ParseRfc3339("2016-12-31T12:00:60Z"));
  CHECK_FALSE(ParseRfc3339("2016-12-31T23:59:60+01:00"));  // 22:59:60 UTC
  // Distinct from both neighbours.
  CHECK_FALSE(SameInstant("2016-12-31T23:59:60Z", "2016-12-31T23:59:59Z"));
  CHECK_FALSE(SameInstant("2016-12-31T23:59:60Z", "2017-01-01T00:00:00Z"));
  CHECK(SameInstant("2016-12-31T23:59:60Z", "2017-01-01T00:59:60+01:00"));
}

TEST_CASE("rfc3339: replays compare by instant, not by text (issue 14)", "[rfc3339]") {
  CHECK(SameInstant("2026-12-12T11:15:00+01:00", "2026-12-12T10:15:00Z"));
  CHECK(SameInstant("2026-12-12T10:15:00Z", "2026-12-12t10:15:00z"));
  CHECK(SameInstant("2026-12-12T10:15:00.500Z", "2026-12-12T10:15:00.5Z"));
  CHECK(SameInstant("2026-12-12T10:15:00.000Z", "2026-12-12T10:15:00Z"));
  CHECK(SameInstant("2026-12-13T00:30:00+14:00", "2026-12-12T10:30:00Z"));
  CHECK(SameInstant("2026-12-31T23:30:00-01:00", "2027-01-01T00:30:00Z"));  // across a year
  CHECK_FALSE(SameInstant("2026-12-12T10:15:00Z", "2026-12-12T10:15:01Z"));
  CHECK_FALSE(SameInstant("2026-12-12T10:15:00.1Z", "2026-12-12T10:15:00.10000000001Z"));
  CHECK_FALSE(SameInstant("2026-12-12T10:15:00+01:00", "2026-12-12T10:15:00Z"));
  // Text that does not parse (rows stored before strict validation): equal text only.
  CHECK(SameInstant("garbage", "garbage"));
  CHECK_FALSE(SameInstant("garbage", "2026-12-12T10:15:00Z"));
  CHECK(ParseRfc3339("1970-01-01T01:00:00+01:00")->unix_seconds == 0);
  CHECK(ParseRfc3339("2026-12-12T10:15:00Z")->unix_seconds == 1797070500);
}

TEST_CASE("rfc3339: formatting", "[rfc3339]") {
  using std::chrono::milliseconds;
  using std::chrono::system_clock;
  CHECK(FormatRfc3339(system_clock::time_point(milliseconds(1234))) == "1970-01-01T00:00:01.234Z");
  CHECK(FormatRfc3339(system_clock::time_point(milliseconds(-1))) == "1969-12-31T23:59:59.999Z");
  CHECK(FormatRfc3339Seconds(1797070500) == "2026-12-12T10:15:00Z");
  const std::string now = FormatRfc3339(system_clock::now());
  CHECK(ParseRfc3339(now));
}
