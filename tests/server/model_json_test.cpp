// The model document format (server/model/model_json.h): writer and parser round trip,
// and the feature bounds of a face.
#include "server/model/model_json.h"

#include <string>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "server/model/train_model.h"

using namespace smiled;
using namespace smiled::server;
using nlohmann::json;

namespace {

storage::TrainingSnapshot Snapshot() {
  storage::TrainingSnapshot s;
  for (int i = 0; i < 16; ++i) {
    storage::FaceWithAggregate f;
    f.face.id = "face" + std::to_string(100 + i);
    f.face.features = {-8.0 + 8.0 * (i % 4), 0.34 + 0.06 * (i / 4), 0.08 * (i % 3)};
    f.aggregate.n = 25;
    f.aggregate.mean = 1.0 + (i / 4) + 0.02 * i;
    f.aggregate.m2 = 0.09 * 24;
    s.faces.push_back(f);
    s.responses += 25;
  }
  s.fingerprint = "rt";
  return s;
}

void CheckSameDocument(const ModelDocument& a, const ModelDocument& b) {
  CHECK(a.version == b.version);
  CHECK(a.created_at == b.created_at);
  CHECK(a.fingerprint == b.fingerprint);
  CHECK(a.labels == b.labels);
  REQUIRE(a.faces.size() == b.faces.size());
  for (std::size_t i = 0; i < a.faces.size(); ++i) {
    CHECK(a.faces[i].id == b.faces[i].id);
    CHECK(a.faces[i].bin == b.faces[i].bin);
    CHECK(a.faces[i].mean == b.faces[i].mean);  // bit for bit (JSON keeps 17 digits)
    for (int j = 0; j < 3; ++j) CHECK(a.faces[i].features[j] == b.faces[i].features[j]);
  }
  CHECK(a.scaling.method == b.scaling.method);
  CHECK(a.scaling.lower == b.scaling.lower);
  CHECK(a.scaling.upper == b.scaling.upper);
  CHECK(a.pvl_defaults.m == b.pvl_defaults.m);
  CHECK(a.pvl_defaults.n == b.pvl_defaults.n);
  CHECK(a.pvl_defaults.t == b.pvl_defaults.t);
  CHECK(a.pvl_defaults.r == b.pvl_defaults.r);
  CHECK(a.pvl_defaults.r_auto_factor == b.pvl_defaults.r_auto_factor);
}

}  // namespace

TEST_CASE("model_json: ModelDocumentToJson and ParseModelDocument round trip", "[model_json]") {
  for (ScalingMethod m : {ScalingMethod::kMinMax, ScalingMethod::kZScore, ScalingMethod::kNone}) {
    for (bool fixed_r : {false, true}) {
      TrainModelOptions o;
      o.scaling = m;
      if (fixed_r) o.pvl.r = 0.4;
      const ModelVersion v = TrainModel(Snapshot(), o, {4, "2026-01-02T03:04:05Z", "fp"});
      REQUIRE(v.outcome == TrainOutcome::kPublished);
      auto parsed = ParseModelDocument(v.model->json());
      REQUIRE(parsed);
      CheckSameDocument(v.model->document(), *parsed);
      CHECK(parsed->json == v.model->json());
      // The parsed document rebuilds a model that samples the same points.
      auto rebuilt = Model::Create(*parsed);
      REQUIRE(rebuilt);
      auto a = v.model->Sample(0, 10, 5, {});
      auto b = (*rebuilt)->Sample(0, 10, 5, {});
      INFO("scaling " << ScalingMethodName(m) << (fixed_r ? ", r = 0.4" : ", r = auto"));
      REQUIRE(a.has_value() == b.has_value());
      if (a) {
        CHECK(a->points == b->points);
      } else {
        CHECK(a.error().ToString() == b.error().ToString());
      }
    }
  }
}

TEST_CASE("model_json: a hand-made document writes and parses back", "[model_json]") {
  ModelDocument doc;
  doc.version = 9;
  doc.created_at = "2026-05-06T07:08:09Z";
  doc.fingerprint = "abc";
  doc.labels = {"None", "High"};
  doc.faces = {{"a", {1.5, 0.25, 0.125}, 2.0, 0}, {"b", {-3.0, 0.5, 0.0}, 4.0, 1}};
  Eigen::VectorXd lo(3), hi(3);
  lo << -3.0, 0.25, 0.0;
  hi << 1.5, 0.5, 0.125;
  doc.scaling = *Scaling::FromParameters(ScalingMethod::kMinMax, lo, hi);
  doc.pvl_defaults.m = 3;
  doc.pvl_defaults.r = 0.7;
  ModelReport report;
  report.bins.k = 2;
  report.defaults.m = 3;
  report.defaults.r = 0.7;
  const std::string text = ModelDocumentToJson(doc, report);
  auto parsed = ParseModelDocument(text);
  REQUIRE(parsed);
  CheckSameDocument(doc, *parsed);
  const json j = json::parse(text);
  CHECK(j["pvl"]["defaults"]["r_rule"] == "fixed");
  CHECK(j["anova"].is_null());  // no table given
}

TEST_CASE("model_json: a face's features are bounded, naming the field", "[model_json]") {
  double f[3];
  auto field_of = [&](const char* text) {
    const Status s = FaceFeaturesFromJson(json::parse(text), "features", f);
    return s.ok() ? std::string("ok") : s.field() + ": " + s.message();
  };
  CHECK(field_of(R"({"lip_corner_angle": 8, "lip_corner_extension": 0.46, "dental_show": 0.08})") ==
        "ok");
  CHECK(field_of(R"({"lip_corner_angle": -90, "lip_corner_extension": 0, "dental_show": 2})") ==
        "ok");
  CHECK(field_of(R"({"lip_corner_angle": 0, "lip_corner_extension": 1e155, "dental_show": 0})") ==
        "features.lip_corner_extension: must be in [0, 2]");
  CHECK(field_of(R"({"lip_corner_angle": 90.5, "lip_corner_extension": 1, "dental_show": 0})") ==
        "features.lip_corner_angle: must be in [-90, 90] degrees");
  CHECK(field_of(R"({"lip_corner_angle": 0, "lip_corner_extension": 1, "dental_show": 2.01})") ==
        "features.dental_show: must be in [0, 2]");
  // Regression: an angle past 180 was refused as "must be in [-180, 180] degrees", the range
  // of the structural check, not the face's.
  CHECK(field_of(R"({"lip_corner_angle": 200, "lip_corner_extension": 1, "dental_show": 0})") ==
        "features.lip_corner_angle: must be in [-90, 90] degrees");
  CHECK(field_of(R"({"lip_corner_angle": 0, "lip_corner_extension": -1, "dental_show": 0})") ==
        "features.lip_corner_extension: must be in [0, 2]");
  // The facecap readings of DESIGN §2 and the sweep corners fit.
  const double readings[][3] = {
      {-1.66, 0.3525, 0.0027}, {11.38, 0.4667, 0.2004}, {16.0, 0.52, 0.24}};
  for (const auto& p : readings) CHECK(CheckFeatureBounds(p, "features").ok());
  // Model documents and solve targets keep the wider structural check.
  CHECK(
      FeaturesFromJson(
          json::parse(R"({"lip_corner_angle": 120, "lip_corner_extension": 3, "dental_show": 0})"),
          "x", f)
          .ok());
}

TEST_CASE("model_json: the perception model's θ and each face's se round trip (issue 13)",
          "[model_json]") {
  const ModelVersion v = TrainModel(Snapshot(), {}, {5, "2026-12-18T12:00:00Z", "fp"});
  REQUIRE(v.model);
  REQUIRE(v.model->document().perception);
  auto doc = ParseModelDocument(v.model->json());
  REQUIRE(doc);
  REQUIRE(doc->perception);
  const PerceptionDocument& a = *v.model->document().perception;
  const PerceptionDocument& b = *doc->perception;
  CHECK(a.theta.length_scales == b.theta.length_scales);  // bit for bit
  CHECK(a.theta.signal_sd == b.theta.signal_sd);
  CHECK(a.theta.noise_sd == b.theta.noise_sd);
  CHECK(a.theta.mean == b.theta.mean);
  CHECK(a.log_marginal_likelihood == b.log_marginal_likelihood);
  CHECK(a.min_confidence == b.min_confidence);
  REQUIRE(doc->faces.size() == v.model->document().faces.size());
  for (std::size_t i = 0; i < doc->faces.size(); ++i) {
    CHECK(doc->faces[i].se == v.model->document().faces[i].se);
    CHECK(doc->faces[i].n == 25);
  }
}

TEST_CASE("model_json: a document without perception or se still loads (issue 13)",
          "[model_json]") {
  const ModelVersion v = TrainModel(Snapshot(), {}, {5, "2026-12-18T12:00:00Z", "fp"});
  REQUIRE(v.model);
  json old = json::parse(v.model->json());
  old.erase("perception");
  for (auto& f : old["training_set"]) f.erase("se");
  auto doc = ParseModelDocument(old.dump());
  REQUIRE(doc);
  CHECK_FALSE(doc->perception);
  CHECK_THAT(doc->perception_note, Catch::Contains("predates"));
  // A document that claims a perception model must carry its θ.
  json broken = json::parse(v.model->json());
  broken["perception"].erase("hyperparameters");
  auto bad = ParseModelDocument(broken.dump());
  REQUIRE_FALSE(bad);
  CHECK(bad.error().code() == StatusCode::kDataLoss);
  CHECK(bad.error().field() == "perception.hyperparameters");
}
