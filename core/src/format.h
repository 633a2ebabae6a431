// core/src/format.h — number formatting for core's error messages (private to core).
#ifndef SMILED_CORE_SRC_FORMAT_H_
#define SMILED_CORE_SRC_FORMAT_H_

#include <string>

namespace smiled {

// Shortest round-trip-ish formatting for messages ("0.02", "1.5e-07"): printf's %.6g.
std::string FormatShort(double x);

}  // namespace smiled

#endif  // SMILED_CORE_SRC_FORMAT_H_
