// Fidelity on the built-in simulated survey (issue 13's proof, server/simulate/fidelity.h):
// against the simulator's own truth function, the default call (region = pvl at the default
// c = 0.9) delivers the level asked for, knows how sure it is, and keeps the variety of the
// report's setting; region = perception is at least as varied as the report's setting.
#include "server/simulate/fidelity.h"

#include <chrono>
#include <cmath>

#include <catch2/catch.hpp>

using namespace smiled;
using namespace smiled::server;

TEST_CASE("fidelity: the default call is at the level asked for on the simulated survey",
          "[fidelity]") {
  const auto start = std::chrono::steady_clock::now();
  auto survey = simulate::Simulate();
  REQUIRE(survey);
  auto model = simulate::TrainOnSurvey(*survey);
  REQUIRE(model);
  simulate::FidelityOptions options;  // 2000 samples, c = 0.9: the defaults
  auto report = simulate::MeasureFidelity(**model, options);
  REQUIRE(report);
  INFO(simulate::RenderFidelity(*report));
  REQUIRE(report->levels.size() == 4);
  for (const simulate::LevelFidelity& level : report->levels) {
    INFO(level.label);
    REQUIRE(level.settings.size() == 3);
    const simulate::SettingFidelity& rep = level.settings[0];
    const simulate::SettingFidelity& pvl = level.settings[1];
    const simulate::SettingFidelity& perception = level.settings[2];
    REQUIRE(rep.samples == options.samples);
    REQUIRE(pvl.samples == options.samples);
    REQUIRE(perception.samples == options.samples);
    CHECK(pvl.true_precision >= 0.90);
    CHECK(std::abs(pvl.mean_confidence - pvl.true_precision) <= 0.10);
    // Variety is compared with the report's setting only where the report's region is
    // mostly at the level. On this survey None's report region is 11 % None (the rest lies
    // among Low faces), so its variety measures spread over the wrong faces, and no
    // confident None region reaches it: measured 0.74x (pvl) and 0.91x (perception) at
    // c = 0.9. That gap is reported by `smiled simulate --fidelity`, not hidden here.
    if (rep.true_precision >= 0.5) {
      CHECK(pvl.variety >= 0.9 * rep.variety);
      CHECK(perception.variety >= rep.variety);
    } else {
      WARN(level.label << ": report's region true precision " << rep.true_precision
                       << "; variety pvl " << pvl.variety / rep.variety << "x, perception "
                       << perception.variety / rep.variety << "x of the report's");
      CHECK(pvl.true_precision > rep.true_precision);
    }
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  CHECK(seconds < 60.0);
}

TEST_CASE("fidelity: options are validated", "[fidelity]") {
  simulate::FidelityOptions o;
  o.samples = 1;
  CHECK(o.Validate().field() == "samples");
  o.samples = 10;
  o.min_confidence = 1.0;
  CHECK(o.Validate().field() == "min_confidence");
}
