#include "format.h"

#include <cstdio>

namespace smiled {

std::string FormatShort(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", x);
  return buf;
}

}  // namespace smiled
