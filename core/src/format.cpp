#include "format.h"

#include <charconv>
#include <cstdio>

namespace smiled {

std::string FormatShort(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", x);
  return buf;
}

std::string FormatRoundTrip(double x) {
  char buf[64];
  const auto res = std::to_chars(buf, buf + sizeof buf, x);
  return std::string(buf, res.ptr);
}

}  // namespace smiled
