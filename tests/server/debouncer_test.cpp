#include "server/trainer/debouncer.h"

#include <atomic>
#include <chrono>
#include <thread>

#include <catch2/catch.hpp>

using namespace std::chrono_literals;
using smiled::server::Debouncer;

namespace {

// Waits up to `limit` for `pred`.
template <typename Pred>
bool WaitFor(Pred pred, std::chrono::milliseconds limit) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(2ms);
  }
  return pred();
}

}  // namespace

TEST_CASE("debouncer: a burst of notifications runs the job once, after the quiet period",
          "[debouncer]") {
  std::atomic<int> runs{0};
  Debouncer d({.quiet = 60ms, .max_staleness = 10s}, [&] { ++runs; });
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < 10; ++i) {
    d.Notify();
    std::this_thread::sleep_for(5ms);
  }
  REQUIRE(WaitFor([&] { return runs.load() == 1; }, 2000ms));
  const auto elapsed = std::chrono::steady_clock::now() - start;
  CHECK(elapsed >= 100ms);  // 10 x 5 ms of notifications + 60 ms of quiet
  std::this_thread::sleep_for(150ms);
  CHECK(runs.load() == 1);
}

TEST_CASE("debouncer: a steady stream cannot postpone the job past max staleness", "[debouncer]") {
  std::atomic<int> runs{0};
  Debouncer d({.quiet = 50ms, .max_staleness = 120ms}, [&] { ++runs; });
  const auto start = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - start < 400ms) {
    d.Notify();  // never quiet for 50 ms
    std::this_thread::sleep_for(10ms);
  }
  CHECK(runs.load() >= 2);
}

TEST_CASE("debouncer: nothing runs without a notification; Stop joins", "[debouncer]") {
  std::atomic<int> runs{0};
  {
    Debouncer d({.quiet = 10ms, .max_staleness = 20ms}, [&] { ++runs; });
    std::this_thread::sleep_for(60ms);
    CHECK(d.runs() == 0);
  }
  CHECK(runs.load() == 0);
}
