// Tests of the default smile solve (smiled/smile_defaults.h; issue 20): shape roles and
// pairs by name, the staged shape sets, and the geometry proof on a synthetic rig with
// asymmetric deltas (the facecap proof is in facecap_test.cpp): at every demo level, left
// and right corners agree, High uses no antagonist or upper-face shape, and every target
// the all-shapes solve reached is still reached.
#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "smiled/rig.h"
#include "smiled/smile_defaults.h"
#include "smiled/solver.h"

namespace smiled {
namespace {

using Json = nlohmann::json;

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  REQUIRE(in.good());
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// A rig whose two sides differ (but reach as far): the right smile is stronger and steeper,
// the jaw pulls the right corner more, the stretch and squint shapes differ in size, the
// neutral right corner sits a little lower and nearer the midline. Points: U, L, C, P_l, P_r, C_r.
Rig AsymmetricRig() {
  Rig rig;
  rig.name = "asymmetric";
  rig.points = {"upper_lip",  "lower_lip",   "mouth_corner_left",
                "pupil_left", "pupil_right", "mouth_corner_right"};
  rig.neutral.resize(3, 6);
  rig.neutral << 0.0, 0.0, 2.3, 3.3, -3.3, -2.25,  //
      -4.30, -4.34, -4.40, 2.6, 2.6, -4.42,        //
      6.0, 6.0, 4.8, 4.2, 4.2, 4.8;
  const auto shape = [&](const std::string& name,
                         std::vector<std::pair<int, Eigen::Vector3d>> moves) {
    Blendshape b{name, name, Eigen::Matrix3Xd::Zero(3, 6)};
    for (const auto& [point, delta] : moves) b.deltas.col(point) = delta;
    rig.blendshapes.push_back(std::move(b));
  };
  shape("mouthSmileLeft", {{2, {0.6, 0.9, -0.3}}});
  shape("mouthSmileRight", {{5, {-0.7, 1.2, -0.2}}});
  shape("mouthStretchLeft", {{2, {0.5, -0.3, -0.2}}});
  shape("mouthStretchRight", {{5, {-0.7, -0.35, -0.2}}});
  shape("mouthUpperUpLeft", {{0, {0.02, 0.25, 0.0}}, {2, {0.0, 0.05, 0.0}}});
  shape("mouthUpperUpRight", {{0, {-0.01, 0.2, 0.0}}, {5, {0.0, 0.08, 0.0}}});
  shape("mouthDimpleLeft", {{2, {0.25, 0.1, -0.3}}});
  shape("mouthDimpleRight", {{5, {-0.2, 0.15, -0.3}}});
  shape("cheekSquintLeft", {{2, {0.05, 0.5, 0.0}}});
  shape("cheekSquintRight", {{5, {-0.02, 0.65, 0.0}}});
  shape("jawOpen", {{1, {0.0, -1.6, -0.4}}, {2, {-0.1, -0.4, 0.0}}, {5, {0.15, -0.55, 0.0}}});
  shape("mouthFrownLeft", {{2, {0.1, -0.6, 0.0}}});
  shape("mouthFrownRight", {{5, {-0.1, -0.5, 0.0}}});
  shape("mouthPucker", {{2, {-0.8, 0.0, 0.3}}, {5, {0.8, 0.0, 0.3}}});
  shape("mouthLeft",
        {{0, {0.4, 0.0, 0.0}}, {1, {0.4, 0.0, 0.0}}, {2, {0.5, 0.0, 0.0}}, {5, {0.3, 0.0, 0.0}}});
  shape("browInnerUp", {});
  REQUIRE(ValidateRig(rig).ok());
  return rig;
}

std::vector<std::pair<std::string, std::vector<FeatureVector>>> DemoLevelPoints() {
  const Json j =
      Json::parse(ReadFile(std::string(SMILED_TEST_DATA_DIR) + "/demo_level_points.json"));
  std::vector<std::pair<std::string, std::vector<FeatureVector>>> out;
  for (const char* level : {"None", "Low", "Medium", "High"}) {
    std::vector<FeatureVector> points;
    for (const Json& p : j["levels"][level]) {
      points.emplace_back(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
    }
    out.emplace_back(level, std::move(points));
  }
  return out;
}

TEST_CASE("smile_defaults: shape roles and mirror names", "[smile_defaults]") {
  CHECK(ClassifyShape("mouthSmileLeft") == ShapeRole::kSmile);
  CHECK(ClassifyShape("jawOpen") == ShapeRole::kSmile);
  CHECK(ClassifyShape("CHEEKSQUINTRIGHT") == ShapeRole::kSmile);
  for (const char* a : {"mouthFrownLeft", "mouthPucker", "mouthFunnel", "mouthPressRight",
                        "mouthRollUpper", "mouthShrugLower"}) {
    CHECK(ClassifyShape(a) == ShapeRole::kAntagonist);
  }
  for (const char* u :
       {"browInnerUp", "eyeBlinkLeft", "eyeSquintRight", "noseSneerLeft", "cheekPuff"}) {
    CHECK(ClassifyShape(u) == ShapeRole::kUpperFace);
  }
  CHECK(ClassifyShape("mouthLeft") == ShapeRole::kOther);
  CHECK(ClassifyShape("jawForward") == ShapeRole::kOther);
  CHECK(MirrorShapeName("mouthSmileLeft") == "mouthSmileRight");
  CHECK(MirrorShapeName("cheekSquintRight") == "cheekSquintLeft");
  CHECK(MirrorShapeName("jawOpen").empty());
}

TEST_CASE("smile_defaults: the default options and stages", "[smile_defaults]") {
  const Rig rig = AsymmetricRig();
  const SolverOptions o = SmileSolverOptions(rig);
  CHECK(o.both_corners);
  CHECK(o.regularization > 0.0);
  CHECK(o.blendshapes ==
        std::vector<std::string>{"mouthSmileLeft", "mouthSmileRight", "mouthStretchLeft",
                                 "mouthStretchRight", "mouthUpperUpLeft", "mouthUpperUpRight",
                                 "mouthDimpleLeft", "mouthDimpleRight", "cheekSquintLeft",
                                 "cheekSquintRight", "jawOpen"});
  // Pairs tied softly (the rig has both corners), none hard.
  CHECK(o.symmetric.empty());
  CHECK(o.coupled.size() == 5);
  CHECK(o.coupling == kPairCoupling);
  // The later stages add the other mouth shapes, the antagonists, then everything.
  CHECK(SmileShapeNames(rig, SmileStage::kMouth).size() == 12);
  CHECK(SmileShapeNames(rig, SmileStage::kAntagonists).size() == 15);
  CHECK(SmileShapeNames(rig, SmileStage::kAll).size() == rig.blendshapes.size());
  // Solvers for the first three: the last adds browInnerUp alone, which moves no feature
  // point, so it would reach no more (left out).
  SmileSolver solver = *SmileSolver::Create(rig);
  REQUIRE(solver.stages().size() == 3);
  CHECK(solver.stages()[0].shapes == o.blendshapes);
  CHECK(solver.stages()[2].stage == SmileStage::kAntagonists);

  // Without a right corner: the pairs are tied hard and the fit reads the left corner.
  Rig left_only = rig;
  left_only.points.pop_back();
  left_only.neutral.conservativeResize(3, 5);
  for (Blendshape& b : left_only.blendshapes) b.deltas.conservativeResize(3, 5);
  const SolverOptions lo = SmileSolverOptions(left_only);
  CHECK(lo.coupled.empty());
  CHECK(lo.symmetric.size() == 5);
  CHECK_FALSE(BlendshapeSolver::Create(left_only, lo)->both_corners());

  // A rig with no ARKit names: every shape that moves a feature point.
  Rig plain = rig;
  for (Blendshape& b : plain.blendshapes) b.name = "s_" + b.name;
  CHECK(SmileShapeNames(plain).size() == rig.blendshapes.size() - 1);  // browInnerUp moves none
}

TEST_CASE("smile_defaults: asymmetric rig smiles are level at every demo level (issue 20)",
          "[smile_defaults]") {
  const Rig rig = AsymmetricRig();
  SmileSolver smile = *SmileSolver::Create(rig);
  SolverOptions all;
  all.regularization = 1e-3;
  BlendshapeSolver before = *BlendshapeSolver::Create(rig, all);
  SolverSummary s = smile.MakeSummary(), b = before.MakeSummary();
  for (const auto& [level, targets] : DemoLevelPoints()) {
    double angle_diff = 0.0, ext_diff = 0.0, excluded = 0.0;
    int reached = 0, reached_before = 0, lost = 0;
    for (const FeatureVector& t : targets) {
      smile.Solve(t, &s);
      before.Solve(t, &b);
      reached += s.reachable ? 1 : 0;
      reached_before += b.reachable ? 1 : 0;
      if (b.reachable && !s.reachable) ++lost;
      if (!s.reachable) continue;
      CHECK(s.max_scaled_error <= 1e-6);
      const FeatureVector left = *RigFeatures(rig, s.weights);
      const FeatureVector right = *RigRightFeatures(rig, s.weights);
      angle_diff = std::max(angle_diff, std::abs(left(0) - right(0)));
      ext_diff = std::max(ext_diff, std::abs(left(1) - right(1)));
      for (std::size_t i = 0; i < rig.blendshapes.size(); ++i) {
        const ShapeRole role = ClassifyShape(rig.blendshapes[i].name);
        if (role == ShapeRole::kAntagonist || role == ShapeRole::kUpperFace) {
          excluded = std::max(excluded, s.weights(static_cast<Eigen::Index>(i)));
        }
      }
    }
    WARN("asymmetric " << level << ": reached " << reached << "/" << targets.size()
                       << " (all-shapes " << reached_before << "), max |angle_L - angle_R| "
                       << angle_diff << " deg, max |ext_L - ext_R| " << ext_diff
                       << ", max antagonist/upper-face weight " << excluded);
    CHECK(lost == 0);
    CHECK(reached > 0);
    CHECK(angle_diff <= 1.0);
    CHECK(ext_diff <= 0.01);
    if (level == "High") CHECK(excluded <= 0.05);
  }
}

TEST_CASE("smile_defaults: an asymmetric rig moves a pair apart to level the corners",
          "[smile_defaults]") {
  const Rig rig = AsymmetricRig();
  SmileSolver smile = *SmileSolver::Create(rig);
  SolverSummary s = smile.MakeSummary();
  REQUIRE(smile.Solve(FeatureVector(8.0, 0.42, 0.05), &s) == 0);
  REQUIRE(s.reachable);
  const double wl = s.weights(FindBlendshape(rig, "mouthSmileLeft"));
  const double wr = s.weights(FindBlendshape(rig, "mouthSmileRight"));
  CHECK(std::abs(wl - wr) > 0.01);  // the sides differ, so the pair moves apart
  CHECK(s.achieved_right(kLipCornerAngle) == Approx(8.0).margin(1e-6));
  CHECK(s.achieved(kLipCornerAngle) == Approx(8.0).margin(1e-6));
  // Deterministic.
  SolverSummary again = smile.MakeSummary();
  smile.Solve(FeatureVector(8.0, 0.42, 0.05), &again);
  CHECK(again.weights == s.weights);
}

}  // namespace
}  // namespace smiled
