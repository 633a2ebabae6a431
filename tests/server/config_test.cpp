// ServeConfig::Validate (every flag is checked once at start-up, naming the flag) and the
// process-wide trade-off concurrency that --tradeoff-concurrency sets.
#include <cmath>

#include <catch2/catch.hpp>

#include "server/config.h"
#include "server/model/model.h"

using smiled::server::Model;
using smiled::server::ServeConfig;

namespace {

// Validate refuses each of `bad` for `member`, naming `flag`, and accepts each of `good`.
template <typename T>
void CheckRange(T ServeConfig::*member, std::initializer_list<T> bad, std::initializer_list<T> good,
                const char* flag) {
  for (T v : bad) {
    ServeConfig c;
    c.*member = v;
    const auto s = c.Validate();
    INFO(flag << " = " << v);
    REQUIRE_FALSE(s.ok());
    CHECK(s.field() == flag);
  }
  for (T v : good) {
    ServeConfig c;
    c.*member = v;
    INFO(flag << " = " << v);
    CHECK(c.Validate().ok());
  }
}

}  // namespace

TEST_CASE("config: the defaults are valid", "[config]") {
  REQUIRE(ServeConfig{}.Validate().ok());
  CHECK(ServeConfig{}.tradeoff_concurrency == 1);
  CHECK(ServeConfig{}.tradeoff_warm_up);
}

TEST_CASE("config: --tradeoff-concurrency must be 1..64", "[config]") {
  CheckRange(&ServeConfig::tradeoff_concurrency, {0, -1, 65, 1000}, {1, 2, 64},
             "--tradeoff-concurrency");
}

TEST_CASE("config: the trade-off concurrency is set process-wide and clamped", "[config]") {
  const int before = Model::MaxConcurrentTradeoffs();
  Model::SetMaxConcurrentTradeoffs(3);
  CHECK(Model::MaxConcurrentTradeoffs() == 3);
  Model::SetMaxConcurrentTradeoffs(0);
  CHECK(Model::MaxConcurrentTradeoffs() == 1);
  Model::SetMaxConcurrentTradeoffs(500);
  CHECK(Model::MaxConcurrentTradeoffs() == 64);
  Model::SetMaxConcurrentTradeoffs(before);
}

TEST_CASE("config: --min-confidence must be in [0, 1)", "[config]") {
  CHECK(ServeConfig{}.min_confidence == 0.9);
  CheckRange(&ServeConfig::min_confidence, {-0.1, 1.0, 1.5, std::nan("")}, {0.0, 0.5, 0.99},
             "--min-confidence");
}

TEST_CASE("config: --pvl-m is 'positives' (the default rule) or an integer kept as given",
          "[config]") {
  CHECK(ServeConfig{}.pvl_m == "positives");
  auto rule = smiled::server::ParsePvlM("positives");
  REQUIRE(rule);
  CHECK_FALSE(rule->has_value());
  auto twelve = smiled::server::ParsePvlM("12");
  REQUIRE(twelve);
  CHECK(*twelve == std::optional<int>(12));
  for (const char* bad : {"", "0", "-3", "8.5", "auto", "1000001"}) {
    INFO(bad);
    auto m = smiled::server::ParsePvlM(bad);
    REQUIRE_FALSE(m);
    CHECK(m.error().field() == "--pvl-m");
    ServeConfig c;
    c.pvl_m = bad;
    CHECK(c.Validate().field() == "--pvl-m");
  }
}

TEST_CASE("config: --alpha below 1/(B + 1) is refused at start (issue 19)", "[config]") {
  // With B = 999 draws the selection-aware p-values are at least 1/1000: a smaller alpha would
  // start a service that never publishes a model.
  CheckRange(&ServeConfig::alpha, {0.0009, 1e-6, 0.0, 1.0, std::nan("")}, {0.001, 0.01, 0.05, 0.5},
             "--alpha");
  ServeConfig c;
  c.alpha = 0.0005;
  CHECK_THAT(c.Validate().message(),
             Catch::Contains("at least 1/(B + 1) = 0.001") && Catch::Contains("B = 999 draws"));
}
