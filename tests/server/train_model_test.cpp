// TrainModel (server/model/train_model.h): a pure function of snapshot, options and stamp.
#include "server/model/train_model.h"

#include <cmath>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "server/model/model_json.h"

using namespace smiled;
using namespace smiled::server;

namespace {

// `groups` groups of `per_group` faces on the sweep grid; group g's faces have mean
// quality base + step * g over n ratings with sample sd `sd`.
storage::TrainingSnapshot Survey(int groups, int per_group, double step, double sd = 0.3,
                                 double jitter = 0.01) {
  const std::int64_t n = 30;
  const double base = 1.0;
  storage::TrainingSnapshot s;
  int i = 0;
  for (int g = 0; g < groups; ++g) {
    for (int j = 0; j < per_group; ++j, ++i) {
      storage::FaceWithAggregate f;
      char id[16];
      std::snprintf(id, sizeof id, "f%03d", i);
      f.face.id = id;
      f.face.features = {-8.0 + 8.0 * (i % 4), 0.34 + 0.06 * ((i / 4) % 4), 0.08 * (i % 3)};
      f.aggregate.n = n;
      f.aggregate.mean = base + step * g + jitter * j;
      f.aggregate.m2 = sd * sd * static_cast<double>(n - 1);
      s.faces.push_back(f);
      s.responses += n;
    }
  }
  s.fingerprint = "test";
  return s;
}

ModelStamp Stamp(std::int64_t version = 3) {
  return {version, "2026-12-18T12:00:00Z", "fp-" + std::to_string(version)};
}

}  // namespace

TEST_CASE("train_model: a clear survey publishes a model with one report per bin", "[train]") {
  const auto snapshot = Survey(4, 5, 1.0);
  const ModelVersion v = TrainModel(snapshot, {}, Stamp());
  REQUIRE(v.outcome == TrainOutcome::kPublished);
  CHECK(v.reason.empty());
  REQUIRE(v.model);
  CHECK(v.model->version() == 3);
  CHECK(v.model->created_at() == "2026-12-18T12:00:00Z");
  CHECK(v.model->fingerprint() == "fp-3");
  CHECK(v.model->labels().size() == 4);
  REQUIRE(v.levels.size() == v.model->labels().size());
  const auto doc = nlohmann::json::parse(v.model->json());
  CHECK(doc["k"] == 4);
  CHECK(doc["data"]["faces"] == 20);
  CHECK(doc["data"]["responses"] == 600);
  CHECK(doc["training_set"].size() == 20);
  for (std::size_t level = 0; level < v.levels.size(); ++level) {
    const auto& label = v.model->labels()[level];
    CHECK(doc["pvl"]["levels"][label]["positives"].size() == v.levels[level].positives.size());
    CHECK(v.levels[level].positives.size() == 5);
  }
  // No clock, no randomness: the same input gives the same document, byte for byte.
  const ModelVersion again = TrainModel(snapshot, {}, Stamp());
  REQUIRE(again.model);
  CHECK(again.model->json() == v.model->json());
}

TEST_CASE("train_model: equal means are insignificant, with every rejected k", "[train]") {
  const ModelVersion v = TrainModel(Survey(1, 12, 0.0, 0.8, /*jitter=*/0.0), {}, Stamp());
  CHECK(v.outcome == TrainOutcome::kInsignificant);
  CHECK_FALSE(v.model);
  CHECK_THAT(v.reason, Catch::Contains("no k in [2, 4] is significant at alpha=0.001 (12 used "
                                       "faces): k=4: "));
  // Said once (regression: the trainer wrapped the core's sentence in one like it).
  CHECK(v.reason.find("no k in") == v.reason.rfind("no k in"));
  CHECK(v.rejected_k.size() == 3);  // k = 4, 3, 2
  CHECK(TrainOutcomeName(v.outcome) == "insignificant");
}

TEST_CASE("train_model: no faces is no data", "[train]") {
  const ModelVersion v = TrainModel(storage::TrainingSnapshot{}, {}, Stamp());
  CHECK(v.outcome == TrainOutcome::kNoData);
  CHECK(v.reason == "no faces are stored yet");
  CHECK_FALSE(v.model);
  CHECK(TrainOutcomeName(v.outcome) == "no_data");
}

TEST_CASE("train_model: failures are outcomes, never crashes", "[train]") {
  SECTION("stored faces outside the feature bounds (regression: 1e155 crashed)") {
    // A data problem (issue 19): plain language, every offending face named, any scaling.
    for (ScalingMethod m : {ScalingMethod::kNone, ScalingMethod::kMinMax, ScalingMethod::kZScore}) {
      auto snapshot = Survey(4, 5, 1.0);
      snapshot.faces[7].face.features = {0.0, 1e155, 0.0};  // brace form: any feature type
      snapshot.faces[3].face.features = {1e300, 0.4, 0.1};
      TrainModelOptions o;
      o.scaling = m;
      const ModelVersion v = TrainModel(snapshot, o, Stamp());
      CHECK(v.outcome == TrainOutcome::kDataProblem);
      CHECK_THAT(v.reason, Catch::Contains("2 stored faces lie outside") &&
                               Catch::Contains("face f003 has lip_corner_angle = 1e+300") &&
                               Catch::Contains("[-90, 90]") && Catch::Contains("f003, f007"));
      CHECK_THAT(v.reason, !Catch::Contains("INVALID_ARGUMENT"));
      CHECK(v.faces == std::vector<std::string>{"f003", "f007"});
      CHECK(v.faces_total == 2);
      CHECK_FALSE(v.model);
    }
  }
  SECTION("every face exactly at one point: a data problem, whatever r") {
    // Regression: with an explicit r the faces at one point trained four "levels".
    for (ScalingMethod m : {ScalingMethod::kNone, ScalingMethod::kMinMax, ScalingMethod::kZScore}) {
      for (bool explicit_r : {false, true}) {
        auto snapshot = Survey(4, 8, 1.0);
        for (auto& f : snapshot.faces) f.face.features = {4.0, 0.43, 0.12};
        TrainModelOptions o;
        o.scaling = m;
        if (explicit_r) o.pvl.r = 0.4;
        INFO("scaling " << static_cast<int>(m) << " explicit r " << explicit_r);
        const ModelVersion v = TrainModel(snapshot, o, Stamp());
        CHECK(v.outcome == TrainOutcome::kDataProblem);
        CHECK_THAT(v.reason, Catch::Contains("all 32 stored faces lie at one point") &&
                                 Catch::Contains("every feature is exactly equal") &&
                                 Catch::Contains("f000, f001, f002, f003, f004, ... (32 in all)"));
        CHECK(v.faces_total == 32);
        REQUIRE(v.faces.size() == kMaxProblemFaces);
        CHECK(v.faces.front() == "f000");
        CHECK(v.faces.back() == "f019");
        CHECK_FALSE(v.model);
      }
    }
  }
  SECTION("most faces at one point: r = auto is 0") {
    for (ScalingMethod m : {ScalingMethod::kMinMax, ScalingMethod::kZScore}) {
      auto snapshot = Survey(4, 8, 1.0);
      for (std::size_t i = 0; i < snapshot.faces.size(); ++i) {
        snapshot.faces[i].face.features = {4.0, 0.43, 0.12};
        if (i % 16 == 15)
          snapshot.faces[i].face.features = {20.0 + static_cast<double>(i), 0.6, 0.3};
      }
      TrainModelOptions o;
      o.scaling = m;
      const ModelVersion v = TrainModel(snapshot, o, Stamp());
      CHECK(v.outcome == TrainOutcome::kDataProblem);
      CHECK_THAT(v.reason, Catch::Contains("30 of the 32 used faces share their point") &&
                               Catch::Contains("1 distinct point") && Catch::Contains("r = auto"));
      CHECK(v.faces_total == 30);
      REQUIRE(v.faces.size() == kMaxProblemFaces);
      CHECK(v.faces.front() == "f000");
      CHECK(v.rejected_k.empty());  // k = 4 was found; the faces are the problem
      CHECK_FALSE(v.model);
    }
  }
  SECTION("faces within 1e-12 of one point: the same data problem, whatever r") {
    for (ScalingMethod m : {ScalingMethod::kMinMax, ScalingMethod::kZScore}) {
      for (bool explicit_r : {false, true}) {
        auto snapshot = Survey(4, 8, 1.0);
        for (std::size_t i = 0; i < snapshot.faces.size(); ++i) {
          const double e = 1e-12 * static_cast<double>(i % 7);
          snapshot.faces[i].face.features = {4.0 + e, 0.43 - e, 0.12 + 0.5 * e};
        }
        TrainModelOptions o;
        o.scaling = m;
        if (explicit_r) o.pvl.r = 0.4;
        const ModelVersion v = TrainModel(snapshot, o, Stamp());
        CHECK(v.outcome == TrainOutcome::kDataProblem);
        CHECK_THAT(v.reason, Catch::Contains("all 32 stored faces lie at one point") &&
                                 Catch::Contains("f000, f001, f002, f003, f004, ... (32 in all)"));
        CHECK(v.faces_total == 32);
        CHECK_FALSE(v.model);
      }
    }
    // A spread of 1e-6 of the features' magnitude is a (tiny) survey, not one point.
    auto snapshot = Survey(4, 8, 1.0);
    for (std::size_t i = 0; i < snapshot.faces.size(); ++i) {
      const double e = 1e-6 * static_cast<double>(i);
      snapshot.faces[i].face.features = {4.0 + 4.0 * e, 0.43 + e, 0.12 + e};
    }
    CHECK(TrainModel(snapshot, {}, Stamp()).outcome != TrainOutcome::kDataProblem);
  }
  SECTION("a corrupt aggregate") {
    auto snapshot = Survey(4, 5, 1.0);
    snapshot.faces[2].aggregate.m2 = -1.0;
    const ModelVersion v = TrainModel(snapshot, {}, Stamp());
    CHECK(v.outcome == TrainOutcome::kFailed);
    CHECK_THAT(v.reason, Catch::Contains("face f002"));
  }
  SECTION("PVL cannot resolve r = auto with too few faces") {
    TrainModelOptions o;
    o.pvl.n = 50;  // more witnesses than faces
    const ModelVersion v = TrainModel(Survey(4, 5, 1.0), o, Stamp());
    CHECK(v.outcome == TrainOutcome::kDataProblem);
    CHECK_THAT(v.reason, Catch::Contains("only 20 faces are used") && Catch::Contains("r = auto"));
    CHECK(v.faces_total == 20);
  }
}

TEST_CASE("train_model: every feature at its bounds trains", "[train]") {
  auto snapshot = Survey(4, 5, 1.0);
  for (std::size_t i = 0; i < 3; ++i) {
    snapshot.faces[i].face.features = {kFeatureBounds[0].lower, kFeatureBounds[1].upper,
                                       kFeatureBounds[2].upper};
    snapshot.faces[i + 3].face.features = {kFeatureBounds[0].upper, kFeatureBounds[1].lower,
                                           kFeatureBounds[2].lower};
  }
  for (ScalingMethod m : {ScalingMethod::kNone, ScalingMethod::kMinMax, ScalingMethod::kZScore}) {
    TrainModelOptions o;
    o.scaling = m;
    CHECK(TrainModel(snapshot, o, Stamp()).outcome == TrainOutcome::kPublished);
  }
}

TEST_CASE("train_model: the fingerprint follows data and options", "[train]") {
  const auto s = Survey(2, 3, 1.0);
  TrainModelOptions a, b;
  b.pvl.m = 9;
  CHECK(ModelFingerprint(s, a) == ModelFingerprint(s, a));
  CHECK(ModelFingerprint(s, a) != ModelFingerprint(s, b));
  auto t = s;
  t.fingerprint = "other";
  CHECK(ModelFingerprint(s, a) != ModelFingerprint(t, a));
}

TEST_CASE("train_model: each face's se is sd/sqrt(n), or the pooled sd's (issue 13)", "[train]") {
  auto snapshot = Survey(4, 5, 1.0, /*sd=*/0.3);
  // Face f003: every rating equal (sd = 0, no usable sd of its own). (n < 2 cannot happen:
  // min_responses >= 2.)
  snapshot.faces[3].aggregate.m2 = 0.0;
  const ModelVersion v = TrainModel(snapshot, {}, Stamp());
  INFO(v.reason);
  REQUIRE(v.outcome == TrainOutcome::kPublished);
  // The pooled within-face sd: sqrt(Σ m2 / Σ (n − 1)) over the used faces with n >= 2.
  const double pooled = std::sqrt(19 * 0.09 * 29 / (20.0 * 29));
  REQUIRE(v.model->document().perception);
  CHECK(v.model->document().perception->pooled_sd == Approx(pooled).epsilon(1e-12));
  for (const ModelFace& f : v.model->document().faces) {
    INFO(f.id);
    CHECK(f.n == 30);
    if (f.id == "f003") {
      CHECK(f.se_pooled);
      CHECK(f.se == Approx(pooled / std::sqrt(30.0)).epsilon(1e-12));
    } else {
      CHECK_FALSE(f.se_pooled);
      CHECK(f.se == Approx(0.3 / std::sqrt(30.0)).epsilon(1e-12));
    }
  }
  const auto doc = nlohmann::json::parse(v.model->json());
  CHECK(doc["training_set"][3]["se_rule"] == "pooled");
  CHECK(doc["training_set"][0]["se_rule"] == "own");
}

TEST_CASE("train_model: every publish fits the perception model (issue 13)", "[train]") {
  const ModelVersion v = TrainModel(Survey(4, 5, 1.0), {}, Stamp());
  REQUIRE(v.outcome == TrainOutcome::kPublished);
  REQUIRE(v.model->perception() != nullptr);
  REQUIRE(v.model->document().perception);
  const PerceptionDocument& p = *v.model->document().perception;
  CHECK(p.theta.length_scales.size() == 3);
  CHECK(std::isfinite(p.log_marginal_likelihood));
  CHECK(p.log_marginal_likelihood == Approx(v.model->perception()->log_marginal_likelihood()));
  CHECK(p.min_confidence == 0.9);
  CHECK(v.model->boundaries().size() == 3);
  const auto doc = nlohmann::json::parse(v.model->json());
  const auto& perception = doc["perception"];
  CHECK(perception["available"] == true);
  CHECK(perception["kernel"] == "matern52_ard");
  CHECK(perception["hyperparameters"]["length_scales"].size() == 3);
  CHECK(perception["loo"]["coverage90"].get<double>() >= 0.0);
  CHECK(perception["boundaries"].size() == 3);
  for (const auto& label : v.model->labels()) {
    INFO(label);
    const auto& level = perception["levels"][label];
    for (const char* setting : {"report", "pvl", "perception"}) {
      INFO(setting);
      REQUIRE(level.contains(setting));
      CHECK(level[setting].contains("estimated_precision"));
      CHECK(level[setting].contains("variety"));
    }
  }
}

TEST_CASE("train_model: min_confidence is validated and part of the fingerprint", "[train]") {
  TrainModelOptions a, b;
  b.min_confidence = 0.8;
  CHECK(a.Fingerprint() != b.Fingerprint());
  for (double bad : {-0.1, 1.0, std::nan("")}) {
    TrainModelOptions o;
    o.min_confidence = bad;
    const Status s = o.Validate();
    INFO(bad);
    CHECK(s.field() == "min_confidence");
  }
}

// Found by probing (issue 13): a calibrated region that its cover cannot prove empty but that
// is too small to sample (on this survey, level 0 at c = 0.9 accepts about 1 proposal in a
// million) was a 503 "attempt cap reached" with Retry-After. It is the 422 empty-region
// (FailedPrecondition), and its message prints the best confidence in full.
TEST_CASE("train_model: a region too small to sample is empty, never unavailable", "[train]") {
  const ModelVersion v = TrainModel(Survey(4, 5, 1.0), {}, Stamp());
  REQUIRE(v.model);
  REQUIRE(v.model->perception() != nullptr);
  int refused = 0;
  for (RegionKind kind : {RegionKind::kPvl, RegionKind::kPerception}) {
    const Calibration c{0.9, kind};
    auto got = v.model->Sample(0, 50, 1, {}, c);
    if (got) continue;
    ++refused;
    CHECK(got.error().code() == StatusCode::kFailedPrecondition);
    CHECK_THAT(got.error().message(), Catch::Contains("too small to sample"));
    auto best = v.model->BestConfidence(0, {}, c);
    REQUIRE(best);
    CHECK_THAT(got.error().message(), Catch::Contains(fmt::format("{}", *best)));
  }
  CHECK(refused > 0);  // the survey does reach the cap; otherwise this test tests nothing
}

TEST_CASE("train_model: a cancelled run publishes nothing, wherever it was cancelled", "[train]") {
  const auto snapshot = Survey(4, 5, 1.0);
  const ModelVersion plain = TrainModel(snapshot, {}, Stamp());
  REQUIRE(plain.outcome == TrainOutcome::kPublished);
  REQUIRE(plain.model->perception());  // so the covers and estimates are asked too
  int asked = 0;
  const ModelVersion watched = TrainModel(snapshot, {}, Stamp(), [&asked] {
    ++asked;
    return false;
  });
  REQUIRE(watched.outcome == TrainOutcome::kPublished);
  CHECK(watched.model->json() == plain.model->json());  // asking changes nothing
  // Asked at the stages and inside every cover build (each depth) and estimate: 12 covers
  // and 12 estimates for 4 levels.
  CHECK(asked > 40);
  for (const int stop_at : {1, asked / 3, (2 * asked) / 3, asked}) {
    INFO("cancelled at ask " << stop_at << " of " << asked);
    int calls = 0;
    const ModelVersion cut = TrainModel(snapshot, {}, Stamp(), [&] { return ++calls >= stop_at; });
    CHECK(cut.outcome == TrainOutcome::kCancelled);
    CHECK(cut.reason == "cancelled: the server is stopping");
    CHECK_FALSE(cut.model);
    CHECK(calls <= stop_at + 2);  // it stopped: at most the checks on the way out
  }
  CHECK(TrainOutcomeName(TrainOutcome::kCancelled) == "cancelled");
}
