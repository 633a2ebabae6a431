// The in-process survey loop (server/simulate/survey_loop.h): it runs what survey/next
// hands out, retrains, measures at checkpoints, and is deterministic; sweep creates nothing.
#include "server/simulate/survey_loop.h"

#include <unistd.h>

#include <filesystem>
#include <string>

#include <catch2/catch.hpp>

using namespace smiled;
using namespace smiled::server;

namespace {

std::string ScratchDb() {
  std::string tmpl = (std::filesystem::temp_directory_path() / "smiled-loop-XXXXXX").string();
  REQUIRE(mkdtemp(tmpl.data()) != nullptr);
  return tmpl + "/loop.db";
}

simulate::SurveyLoopOptions Small(const std::string& policy) {
  simulate::SurveyLoopOptions o;
  o.policy = policy;
  o.responses = 1000;
  o.retrain_every = 500;
  o.checkpoints = {500, 1000};
  o.fidelity.samples = 200;
  o.db_path = ScratchDb();
  return o;
}

}  // namespace

TEST_CASE("survey loop: adaptive creates stimuli and measures at checkpoints", "[loop]") {
  const auto o = Small("adaptive");
  auto run = simulate::RunSurveyLoop(o);
  REQUIRE(run);
  REQUIRE(run->size() == 2);
  const auto& last = run->back();
  CHECK(last.responses == 1000);
  CHECK(last.model_version >= 1);
  REQUIRE(last.fidelity);
  CHECK(last.fidelity->levels.size() >= 2);
  // After the first model (500 responses) 80 % of picks may go to new stimuli.
  CHECK(last.adaptive_faces > 0);
  CHECK(last.adaptive_faces <= o.adaptive.max_faces);
  CHECK(last.adaptive_responses > 0);
  CHECK(last.faces == 64 + last.adaptive_faces);
  CHECK(run->front().adaptive_faces == 0);  // no model before the first retrain
  const std::string text = simulate::RenderCheckpoint(o.policy, last);
  CHECK(text.find("true_precision=") != std::string::npos);
  // Deterministic: the same options on a fresh database give the same numbers.
  auto again = simulate::RunSurveyLoop(Small("adaptive"));
  REQUIRE(again);
  CHECK(simulate::RenderCheckpoint(o.policy, again->back()) == text);
  std::filesystem::remove_all(std::filesystem::path(o.db_path).parent_path());
}

TEST_CASE("survey loop: sweep rates the sweep only; options are checked", "[loop]") {
  auto o = Small("sweep");
  o.checkpoints = {1000};
  o.fidelity.samples = 100;
  auto run = simulate::RunSurveyLoop(o);
  REQUIRE(run);
  REQUIRE(run->size() == 1);
  CHECK(run->back().adaptive_faces == 0);
  CHECK(run->back().faces == 64);
  auto again = simulate::RunSurveyLoop(o);  // the database is no longer empty
  REQUIRE_FALSE(again);
  CHECK(again.error().field() == "db_path");
  std::filesystem::remove_all(std::filesystem::path(o.db_path).parent_path());
  o.policy = "random";
  auto bad = simulate::RunSurveyLoop(o);
  REQUIRE_FALSE(bad);
  CHECK(bad.error().field() == "policy");
}
