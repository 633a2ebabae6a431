// ServeConfig::Validate (every flag is checked once at start-up, naming the flag) and the
// process-wide trade-off concurrency that --tradeoff-concurrency sets.
#include <cmath>

#include <catch2/catch.hpp>

#include "server/config.h"
#include "server/model/model.h"

using smiled::server::Model;
using smiled::server::ServeConfig;

TEST_CASE("config: the defaults are valid", "[config]") {
  REQUIRE(ServeConfig{}.Validate().ok());
  CHECK(ServeConfig{}.tradeoff_concurrency == 1);
  CHECK_FALSE(ServeConfig{}.tradeoff_warm_up);
}

TEST_CASE("config: --tradeoff-concurrency must be 1..64", "[config]") {
  for (int bad : {0, -1, 65, 1000}) {
    ServeConfig c;
    c.tradeoff_concurrency = bad;
    const auto s = c.Validate();
    INFO(bad);
    REQUIRE_FALSE(s.ok());
    CHECK(s.field() == "--tradeoff-concurrency");
  }
  for (int good : {1, 2, 64}) {
    ServeConfig c;
    c.tradeoff_concurrency = good;
    CHECK(c.Validate().ok());
  }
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
  for (double bad : {-0.1, 1.0, 1.5, std::nan("")}) {
    ServeConfig c;
    c.min_confidence = bad;
    const auto s = c.Validate();
    INFO(bad);
    REQUIRE_FALSE(s.ok());
    CHECK(s.field() == "--min-confidence");
  }
  for (double good : {0.0, 0.5, 0.99}) {
    ServeConfig c;
    c.min_confidence = good;
    CHECK(c.Validate().ok());
  }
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
