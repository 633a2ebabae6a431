// core/src/format.h — number formatting for core's error messages (private to core).
#ifndef SMILED_CORE_SRC_FORMAT_H_
#define SMILED_CORE_SRC_FORMAT_H_

#include <string>

namespace smiled {

// Shortest round-trip-ish formatting for messages ("0.02", "1.5e-07"): printf's %.6g.
std::string FormatShort(double x);

// The shortest text that reads back as the same double ("0.1", "0.9999629281501837"):
// std::to_chars. For values a message compares with another (c against a best confidence).
std::string FormatRoundTrip(double x);

}  // namespace smiled

#endif  // SMILED_CORE_SRC_FORMAT_H_
