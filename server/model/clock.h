// server/model/clock.h — the wall clock as an injected dependency (STYLE.md: no global
// clock reads). main/app wire SystemClock(); tests pass a fake that returns what they set.
#ifndef SMILED_SERVER_MODEL_CLOCK_H_
#define SMILED_SERVER_MODEL_CLOCK_H_

#include <chrono>
#include <functional>

namespace smiled::server {

using WallClock = std::function<std::chrono::system_clock::time_point()>;

// std::chrono::system_clock::now.
inline WallClock SystemClock() {
  return [] { return std::chrono::system_clock::now(); };
}

}  // namespace smiled::server

#endif  // SMILED_SERVER_MODEL_CLOCK_H_
