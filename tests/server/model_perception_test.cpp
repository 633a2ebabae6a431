// The perception half of Model (server/model/model_perception.cpp, issue 13): calibrated
// generation, the report's setting unchanged at c = 0, empty regions, rebuilding from the
// document, and old documents without a perception model.
#include <cmath>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "server/model/model.h"
#include "server/model/model_json.h"
#include "server/model/train_model.h"
#include "server/simulate/fidelity.h"
#include "server/simulate/simulate.h"
#include "smiled/sampler.h"

using namespace smiled;
using namespace smiled::server;

namespace {

// One model of the simulated demo survey for the whole file (training takes seconds).
std::shared_ptr<const Model> DemoModel() {
  static const std::shared_ptr<const Model> model = [] {
    auto survey = simulate::Simulate();
    REQUIRE(survey);
    auto m = simulate::TrainOnSurvey(*survey);
    REQUIRE(m);
    return *m;
  }();
  return model;
}

// The document of `model` without what issue 13 added (a document written before it).
std::string OldDocument(const Model& model) {
  auto doc = nlohmann::json::parse(model.json());
  doc.erase("perception");
  for (auto& f : doc["training_set"]) {
    f.erase("se");
    f.erase("n");
    f.erase("se_rule");
  }
  return doc.dump();
}

}  // namespace

TEST_CASE("model_perception: c = 0 with region = pvl gives the report's points", "[perception]") {
  const auto model = DemoModel();
  REQUIRE(model->perception() != nullptr);
  for (int level = 0; level < static_cast<int>(model->labels().size()); ++level) {
    INFO(model->labels()[static_cast<std::size_t>(level)]);
    // The reference: the PVL cover of the level's default classifier, as before issue 13.
    auto classifier = PvlClassifier::Train(model->data(), level, model->document().pvl_defaults);
    REQUIRE(classifier);
    auto cover = PvlCover::Build(*classifier);
    REQUIRE(cover);
    SampleOptions o;
    o.count = 25;
    o.seed = 42;
    auto expected = SampleExact(*cover, o);
    REQUIRE(expected);
    auto got = model->Sample(level, 25, 42, {}, Calibration{0.0, RegionKind::kPvl});
    REQUIRE(got);
    REQUIRE(got->points.size() == 25);
    for (std::size_t i = 0; i < 25; ++i) {
      for (int j = 0; j < 3; ++j) {
        CHECK(got->points[i][j] == expected->points(static_cast<Eigen::Index>(i), j));
      }
    }
    // ... plus the new fields.
    CHECK(got->confidence.size() == 25);
    CHECK(got->quality.size() == 25);
    REQUIRE(got->estimate);
    CHECK(got->estimate->samples == kEstimateSamples);
    CHECK(got->note.empty());
  }
}

TEST_CASE("model_perception: calibrated regions keep only confident points", "[perception]") {
  const auto model = DemoModel();
  for (RegionKind kind : {RegionKind::kPvl, RegionKind::kPerception}) {
    for (int level = 0; level < static_cast<int>(model->labels().size()); ++level) {
      INFO(std::string(RegionKindName(kind)) << " " << level);
      const Calibration c{0.9, kind};
      auto got = model->Sample(level, 40, 7, {}, c);
      REQUIRE(got);
      REQUIRE(got->points.size() == 40);
      for (std::size_t i = 0; i < 40; ++i) {
        CHECK(got->confidence[i] >= 0.9);
        auto p = model->Perceive(got->points[i].data());
        REQUIRE(p);
        CHECK(p->confidence[static_cast<std::size_t>(level)] == Approx(got->confidence[i]));
        if (kind == RegionKind::kPvl) {
          auto in = model->Predict(level, got->points[i].data(), {});
          REQUIRE(in);
          CHECK(*in);
        }
      }
      REQUIRE(got->estimate);
      CHECK(got->estimate->precision >= 0.9);
      // Deterministic per seed.
      auto again = model->Sample(level, 40, 7, {}, c);
      REQUIRE(again);
      CHECK(again->points == got->points);
    }
  }
}

TEST_CASE("model_perception: an empty region names the level, c and the best confidence",
          "[perception]") {
  // Noisy ratings (se ≈ 0.37 against levels 1 wide): no point of a middle level is 99.9 %
  // sure, so that region is empty, and says how sure the best point is.
  storage::TrainingSnapshot s;
  for (int i = 0; i < 24; ++i) {
    storage::FaceWithAggregate f;
    f.face.id = "f" + std::to_string(100 + i);
    f.face.features = {-8.0 + 8.0 * (i % 4), 0.34 + 0.06 * ((i / 4) % 4), 0.08 * (i % 3)};
    f.aggregate.n = 30;
    f.aggregate.mean = 1.0 + (i / 6) + 0.01 * (i % 6);
    f.aggregate.m2 = 4.0 * 29;  // sd = 2
    s.faces.push_back(f);
    s.responses += 30;
  }
  s.fingerprint = "noisy";
  const ModelVersion v = TrainModel(s, {}, {1, "2026-12-18T12:00:00Z", "noisy"});
  REQUIRE(v.outcome == TrainOutcome::kPublished);
  REQUIRE(v.model->labels().size() >= 3);
  REQUIRE(v.model->perception() != nullptr);
  for (RegionKind kind : {RegionKind::kPvl, RegionKind::kPerception}) {
    const Calibration c{0.999, kind};
    auto got = v.model->Sample(1, 1, 1, {}, c);
    REQUIRE_FALSE(got);
    CHECK(got.error().code() == StatusCode::kFailedPrecondition);
    CHECK_THAT(got.error().message(), Catch::Contains(v.model->labels()[1]) &&
                                          Catch::Contains("0.999") &&
                                          Catch::Contains("best confidence"));
    auto best = v.model->BestConfidence(1, {}, c);
    REQUIRE(best);
    CHECK(*best < 0.999);
    CHECK(*best > 0.0);
  }
}

TEST_CASE("model_perception: a bad min_confidence names the field", "[perception]") {
  const auto model = DemoModel();
  for (double bad : {-0.1, 1.0, std::nan("")}) {
    auto got = model->Sample(0, 1, 1, {}, Calibration{bad, RegionKind::kPvl});
    REQUIRE_FALSE(got);
    CHECK(got.error().field() == "min_confidence");
  }
}

TEST_CASE("model_perception: a rebuilt document perceives and samples identically",
          "[perception]") {
  const auto model = DemoModel();
  auto doc = ParseModelDocument(model->json());
  REQUIRE(doc);
  REQUIRE(doc->perception);
  auto rebuilt = Model::Create(std::move(*doc));
  REQUIRE(rebuilt);
  REQUIRE((*rebuilt)->perception() != nullptr);
  CHECK((*rebuilt)->boundaries() == model->boundaries());
  const double raw[3] = {4.0, 0.45, 0.1};
  auto a = model->Perceive(raw);
  auto b = (*rebuilt)->Perceive(raw);
  REQUIRE(a);
  REQUIRE(b);
  CHECK(a->quality.mean == b->quality.mean);
  CHECK(a->quality.sd == b->quality.sd);
  CHECK(a->confidence == b->confidence);
  auto sa = model->Sample(3, 20, 9, {}, Calibration{0.9, RegionKind::kPerception});
  auto sb = (*rebuilt)->Sample(3, 20, 9, {}, Calibration{0.9, RegionKind::kPerception});
  REQUIRE(sa);
  REQUIRE(sb);
  CHECK(sa->points == sb->points);
}

TEST_CASE("model_perception: an old document loads without a perception model", "[perception]") {
  const auto model = DemoModel();
  auto doc = ParseModelDocument(OldDocument(*model));
  REQUIRE(doc);
  CHECK_FALSE(doc->perception);
  CHECK(std::isnan(doc->faces.front().se));
  auto old = Model::Create(std::move(*doc));
  REQUIRE(old);
  CHECK((*old)->perception() == nullptr);
  // c > 0 behaves as c = 0, with a note; the points are the report's.
  auto got = (*old)->Sample(1, 10, 5, {}, Calibration{0.9, RegionKind::kPvl});
  REQUIRE(got);
  CHECK(got->calibration.min_confidence == 0.0);
  CHECK_THAT(got->note, Catch::Contains("no perception model"));
  CHECK(got->confidence.empty());
  CHECK_FALSE(got->estimate);
  auto report = model->Sample(1, 10, 5, {}, Calibration{0.0, RegionKind::kPvl});
  REQUIRE(report);
  CHECK(got->points == report->points);
  // region = perception needs the model.
  auto perception = (*old)->Sample(1, 1, 5, {}, Calibration{0.9, RegionKind::kPerception});
  REQUIRE_FALSE(perception);
  CHECK(perception.error().field() == "region");
  const double raw[3] = {0.0, 0.4, 0.0};
  CHECK_FALSE((*old)->Perceive(raw));
}

// GET /v1/model/calibration computed the O(n³) leave-one-out at every request (about a
// second of CPU at 2,000 faces, on an unauthenticated route); the model keeps it.
TEST_CASE("model_perception: the leave-one-out diagnostics are computed once per model",
          "[perception]") {
  auto survey = simulate::Simulate();
  REQUIRE(survey);
  auto fresh = simulate::TrainOnSurvey(*survey);  // its own model: nothing computed yet
  REQUIRE(fresh);
  const Model& model = **fresh;
  REQUIRE(model.perception() != nullptr);
  std::vector<std::shared_ptr<const LooDiagnostics>> got(8);
  std::vector<std::thread> threads;
  for (std::size_t t = 0; t < got.size(); ++t) {
    threads.emplace_back([&got, &model, t] { got[t] = model.LeaveOneOut(); });
  }
  for (std::thread& t : threads) t.join();
  const Result<LooDiagnostics> direct = model.perception()->LeaveOneOut();
  REQUIRE(direct.has_value());
  for (const auto& loo : got) {
    REQUIRE(loo != nullptr);
    CHECK(loo.get() == got.front().get());  // one computation, shared
  }
  CHECK(model.LeaveOneOut().get() == got.front().get());
  CHECK(got.front()->mean == direct->mean);
  CHECK(got.front()->sd == direct->sd);
  CHECK(got.front()->rmse == direct->rmse);
  // The document's figures are the same diagnostics (from the trainer's fit).
  REQUIRE(model.document().perception);
  CHECK(model.document().perception->loo_rmse == Approx(direct->rmse).epsilon(1e-12));
}

TEST_CASE("model_perception: the trade-off curve estimates precision per m", "[perception]") {
  const auto model = DemoModel();
  auto curve = model->Tradeoff(3, 4, 6, {}, kDefaultPrecisionFloor);
  REQUIRE(curve);
  REQUIRE((*curve)->estimated.size() == (*curve)->holdout.curve.size());
  for (const RegionEstimate& e : (*curve)->estimated) {
    CHECK(e.samples == kTradeoffEstimateSamples);
    CHECK(e.precision >= 0.0);
    CHECK(e.precision <= 1.0);
  }
  auto by_estimate = model->AutoM(3, {}, 0.5, AutoMBy::kEstimated);
  REQUIRE(by_estimate);
  CHECK(*by_estimate >= 1);
}
