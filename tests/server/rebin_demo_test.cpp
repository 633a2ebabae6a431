// Issue 19 §1 on the built-in demo survey (server/simulate): the selection-aware choice of
// k still gives the demo its four levels, through TrainModel as the trainer runs it, and the
// model document carries both p-values.
#include <map>
#include <string>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "server/model/model_json.h"
#include "server/model/train_model.h"
#include "server/simulate/simulate.h"

using namespace smiled;
using namespace smiled::server;

namespace {

// The snapshot the store would hand the trainer after `serve --demo`.
storage::TrainingSnapshot DemoSnapshot() {
  auto survey = simulate::Simulate();
  REQUIRE(survey);
  std::map<std::string, Aggregate> agg;
  for (const storage::Response& r : survey->responses) {
    REQUIRE(agg[r.face_id].Add(static_cast<double>(r.quality)).ok());
  }
  storage::TrainingSnapshot s;
  for (const storage::Face& f : survey->faces) {
    storage::FaceWithAggregate fa;
    fa.face = f;
    const Aggregate& a = agg[f.id];
    fa.aggregate.n = a.n();
    fa.aggregate.mean = a.mean();
    fa.aggregate.m2 = a.m2();
    s.faces.push_back(fa);
    s.responses += a.n();
  }
  s.fingerprint = "demo";
  return s;
}

}  // namespace

TEST_CASE("rebin_demo: the demo survey still gets k = 4, decided selection-aware", "[rebin]") {
  const auto snapshot = DemoSnapshot();
  const ModelVersion v = TrainModel(snapshot, {}, {1, "2026-12-18T12:00:00Z", "fp"});
  REQUIRE(v.outcome == TrainOutcome::kPublished);
  REQUIRE(v.model);
  const auto doc = nlohmann::json::parse(v.model->json());
  CHECK(doc["k"] == 4);
  CHECK(doc["k_decision"]["by"] == "selection-aware");
  CHECK(doc["k_decision"]["noise"] == "pooled-sd");
  CHECK(doc["k_decision"]["draws"] == 999);
  CHECK(doc["k_decision"]["stop_after"] == 1);  // h = ceil(alpha (B + 1)) = 1
  CHECK(doc["k_decision"]["seed"] == 19);
  CHECK(doc["anova"]["p_selection"].get<double>() == 1.0 / 1000.0);
  CHECK(doc["anova"]["p"].get<double>() < 1e-10);  // the classic p is still reported
  int adjacent = 0;
  for (const auto& p : doc["posthoc"]["pairs"]) {
    CHECK(p.contains("p_selection") == p["adjacent"].get<bool>());
    if (p.contains("p_selection")) {
      ++adjacent;
      CHECK(p["p_selection"].get<double>() <= 0.001);
    }
  }
  CHECK(adjacent == 3);
  CHECK(doc["rejected_k"].empty());

  // The classic decision (the report's rule) agrees on the demo.
  TrainModelOptions classic;
  classic.rebin.selection.decision = KDecision::kClassic;
  const ModelVersion c = TrainModel(snapshot, classic, {1, "2026-12-18T12:00:00Z", "fp"});
  REQUIRE(c.model);
  const auto cdoc = nlohmann::json::parse(c.model->json());
  CHECK(cdoc["k"] == 4);
  CHECK(cdoc["k_decision"]["by"] == "classic");
  CHECK_FALSE(cdoc["anova"].contains("p_selection"));
}
