// Tests on the real facecap rig (../shared/rigs, read from $SMILED_RIGS_DIR; CTest reports
// SKIPPED when it is absent): both loaders, the DESIGN §2 cross-check values, the frame
// change between them, a plain re-encoding of the GLB, and solve round trips.
#include <array>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "facecap_fixture.h"
#include "smiled/features.h"
#include "smiled/random.h"
#include "smiled/rig.h"
#include "smiled/rig_io.h"
#include "smiled/smile_defaults.h"
#include "smiled/solver.h"

namespace smiled::testing {
struct PlainMesh {
  Eigen::Matrix3Xf positions;
  std::vector<Eigen::Matrix3Xf> targets;
  std::vector<std::string> target_names;
  std::vector<std::uint32_t> indices;
};
// Defined in rig_io_test.cpp (same executable).
std::vector<std::uint8_t> WritePlainGlb(const PlainMesh& mesh, const nlohmann::json& nodes);
}  // namespace smiled::testing

namespace smiled {
namespace {

using Json = nlohmann::json;

using test::DemoLevelPoints;
using test::FacecapSpec;
using test::GlbBytes;
using test::GlbRig;
using test::JsonRig;
using test::ReadFile;
using test::RigToScene;

FeatureVector FeaturesAt(const Rig& rig, const std::vector<std::pair<std::string, double>>& named) {
  Result<Eigen::VectorXd> w = WeightsFromNames(rig, named);
  REQUIRE(w.has_value());
  Result<FeatureVector> f = RigFeatures(rig, *w);
  REQUIRE(f.has_value());
  return *f;
}

const std::vector<std::string>& MouthSubset() {
  static const std::vector<std::string> names = {
      "jawOpen",           "mouthSmileLeft",     "mouthSmileRight",     "mouthFrownLeft",
      "mouthFrownRight",   "mouthStretchLeft",   "mouthStretchRight",   "mouthUpperUpLeft",
      "mouthUpperUpRight", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthPucker"};
  return names;
}

TEST_CASE("facecap: compact rig reads the DESIGN §2 / README cross-check values", "[facecap]") {
  const Rig& rig = JsonRig();
  REQUIRE(rig.blendshapes.size() == 52);
  CHECK(rig.blendshapes[FindBlendshape(rig, "mouthSmileLeft")].source_name == "mouthSmile_L");
  struct Row {
    std::vector<std::pair<std::string, double>> weights;
    double angle, extension, dental;
  };
  const std::vector<Row> rows = {
      {{}, -1.66, 0.3525, 0.0027},
      {{{"mouthSmileLeft", 1}}, 10.60, 0.4911, 0.0024},
      {{{"mouthSmileLeft", 1}, {"mouthSmileRight", 1}}, 6.08, 0.4854, 0.0021},
      {{{"jawOpen", 1}}, 25.03, 0.2963, 0.6637},
      {{{"mouthStretchLeft", 1}}, -12.16, 0.4290, 0.0019},
      {{{"mouthFrownLeft", 1}}, -12.38, 0.3904, 0.0003},
      {{{"mouthSmileLeft", 1}, {"mouthSmileRight", 1}, {"jawOpen", 0.3}}, 11.38, 0.4667, 0.2004},
      {{{"mouthUpperUpLeft", 1},
        {"mouthUpperUpRight", 1},
        {"mouthLowerDownLeft", 1},
        {"mouthLowerDownRight", 1}},
       -0.98,
       0.3553,
       0.3108}};
  for (const Row& row : rows) {
    const FeatureVector f = FeaturesAt(rig, row.weights);
    INFO("features " << f.transpose());
    CHECK(std::abs(f(0) - row.angle) <= 0.005 + 1e-9);
    CHECK(std::abs(f(1) - row.extension) <= 0.00005 + 1e-9);
    CHECK(std::abs(f(2) - row.dental) <= 0.00005 + 1e-9);
  }
}

TEST_CASE("facecap: GLB (meshopt + quantised) loads; neutral in the world frame", "[facecap]") {
  const Rig& rig = GlbRig();
  REQUIRE(rig.blendshapes.size() == 52);
  CHECK(rig.blendshapes[FindBlendshape(rig, "mouthSmileLeft")].source_name == "mouthSmile_L");
  CHECK(FindBlendshape(rig, "browInnerUp") == 0);
  const FeatureVector f = FeaturesAt(rig, {});
  INFO("neutral " << f.transpose());
  CHECK(std::abs(f(0) - -2.335) <= 0.0005 + 1e-9);
  CHECK(std::abs(f(1) - 0.35260) <= 0.000005 + 1e-9);
  CHECK(std::abs(f(2) - 0.002679) <= 0.0000005 + 1e-9);

  // node:NAME pupils (eyeball pivots): the pupil line is the same, so are the features.
  Result<Rig> nodes = LoadGltfRig(GlbBytes(), FacecapSpec(true));
  REQUIRE(nodes.has_value());
  const FeatureVector g = FeaturesAt(*nodes, {{"mouthSmileLeft", 0.7}, {"jawOpen", 0.2}});
  const FeatureVector h = FeaturesAt(rig, {{"mouthSmileLeft", 0.7}, {"jawOpen", 0.2}});
  CHECK((g - h).cwiseAbs().maxCoeff() < 1e-4);
}

TEST_CASE("facecap: both loaders give the same control points after the frame change",
          "[facecap]") {
  const Rig& json = JsonRig();
  const Rig& glb = GlbRig();
  const Eigen::Matrix4d m = RigToScene();
  const Eigen::Matrix3d a = m.topLeftCorner<3, 3>();
  // The matrix is printed with 6 decimals (relative 1e-5); rig coordinates reach 9 cm,
  // scene units are 0.1 of that: allow 2e-5 scene units (0.2 mm).
  const double tol = 2e-5;
  double worst_point = 0.0, worst_delta = 0.0;
  for (const std::string& name : glb.points) {
    const int i = FindControlPoint(json, name);
    const int j = FindControlPoint(glb, name);
    REQUIRE(i >= 0);
    const Eigen::Vector3d mapped = a * json.neutral.col(i) + m.topRightCorner<3, 1>();
    worst_point = std::max(worst_point, (mapped - glb.neutral.col(j)).norm());
    for (std::size_t b = 0; b < glb.blendshapes.size(); ++b) {
      const int bj = FindBlendshape(json, glb.blendshapes[b].name);
      REQUIRE(bj >= 0);
      CHECK(json.blendshapes[static_cast<std::size_t>(bj)].source_name ==
            glb.blendshapes[b].source_name);
      const Eigen::Vector3d d = a * json.blendshapes[static_cast<std::size_t>(bj)].deltas.col(i);
      worst_delta = std::max(worst_delta, (d - glb.blendshapes[b].deltas.col(j)).norm());
    }
  }
  INFO("worst point error " << worst_point << ", worst delta error " << worst_delta);
  CHECK(worst_point < tol);
  CHECK(worst_delta < tol);
}

TEST_CASE("facecap: a plain re-encoding of the GLB loads to the same rig", "[facecap]") {
  Result<GltfPrimitiveData> prim = ReadGltfPrimitive(GlbBytes(), 2, 0);
  REQUIRE(prim.has_value());
  CHECK(prim->positions.cols() == 2694);
  CHECK(prim->targets.size() == 52);
  CHECK(prim->indices.size() == 15096);  // meshopt TRIANGLES mode, all < 2694 (checked)
  // Eyes and teeth decode too (OCTAHEDRAL / QUATERNION / EXPONENTIAL views are other
  // attributes; POSITION of every mesh is plain ATTRIBUTES).
  for (int mesh : {0, 1, 3}) CHECK(ReadGltfPrimitive(GlbBytes(), mesh, 0).has_value());

  // Nodes of the original (same names and transforms), only node 2 keeps a mesh.
  const std::vector<std::uint8_t>& glb = GlbBytes();
  const std::uint32_t json_length =
      static_cast<std::uint32_t>(glb[12] | glb[13] << 8 | glb[14] << 16 | glb[15] << 24);
  const Json original = Json::parse(glb.begin() + 20, glb.begin() + 20 + json_length);
  Json nodes = original["nodes"];
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    if (nodes[i].contains("mesh")) nodes[i].erase("mesh");
  }
  nodes[2]["mesh"] = 0;
  // Root first: the writer's scene lists node 0; the loader does not depend on it.
  testing::PlainMesh mesh{prim->positions, prim->targets, prim->target_names, prim->indices};
  const std::vector<std::uint8_t> plain = testing::WritePlainGlb(mesh, nodes);
  GltfRigSpec spec = FacecapSpec(false);
  spec.mesh = 0;
  Result<Rig> rig = LoadGltfRig(plain, spec);
  REQUIRE(rig.has_value());
  const Rig& packed = GlbRig();
  REQUIRE(rig->points == packed.points);
  CHECK((rig->neutral - packed.neutral).cwiseAbs().maxCoeff() < 1e-6);
  for (std::size_t b = 0; b < packed.blendshapes.size(); ++b) {
    CHECK(rig->blendshapes[b].name == packed.blendshapes[b].name);
    CHECK((rig->blendshapes[b].deltas - packed.blendshapes[b].deltas).cwiseAbs().maxCoeff() < 1e-6);
  }
  // And through the compact JSON form, bit for bit.
  Result<Rig> stored = ParseCompactRig(WriteCompactRig(packed));
  REQUIRE(stored.has_value());
  CHECK(stored->neutral == packed.neutral);
  for (std::size_t b = 0; b < packed.blendshapes.size(); ++b) {
    CHECK(stored->blendshapes[b].deltas == packed.blendshapes[b].deltas);
    CHECK(stored->blendshapes[b].source_name == packed.blendshapes[b].source_name);
  }
}

// Random reachable weights → features → solve → achieved within 1e-6 (scaled units).
void RoundTrip(const Rig& rig, const std::vector<std::string>& subset, double lambda, int trials,
               std::uint64_t seed) {
  SolverOptions options;
  options.blendshapes = subset;
  options.regularization = lambda;
  Result<BlendshapeSolver> solver = BlendshapeSolver::Create(rig, options);
  REQUIRE(solver.has_value());
  SolverOptions plain = options;
  plain.regularization = 0.0;
  BlendshapeSolver unregularised = *BlendshapeSolver::Create(rig, plain);
  SolverSummary summary = solver->MakeSummary();
  SolverSummary summary0 = unregularised.MakeSummary();
  Rng rng = MakeRng(seed);
  int nearer = 0;
  std::vector<int> iterations;
  for (int t = 0; t < trials; ++t) {
    Eigen::VectorXd w = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(rig.blendshapes.size()));
    for (const std::string& name : solver->blendshape_names()) {
      const int b = FindBlendshape(rig, name);
      const bool active =
          subset.empty() || std::find(subset.begin(), subset.end(), name) != subset.end();
      if (active) w(b) = Uniform01(rng) * (subset.empty() ? 0.5 : 1.0);
    }
    const FeatureVector target = *RigFeatures(rig, w);
    solver->Solve(target, &summary);
    INFO("trial " << t << " target " << target.transpose() << " achieved "
                  << summary.achieved.transpose() << " termination "
                  << SolverTerminationName(summary.termination));
    const Eigen::Vector3d scaled = (summary.achieved - target).cwiseQuotient(kDefaultFeatureScale);
    CHECK(scaled.cwiseAbs().maxCoeff() <= 1e-6);
    CHECK(summary.reachable);
    CHECK(summary.termination == SolverTermination::kConverged);
    CHECK((summary.weights.array() >= -1e-15).all());
    CHECK((summary.weights.array() <= 1 + 1e-15).all());
    // The achieved features really are those of the returned weights.
    CHECK((*RigFeatures(rig, summary.weights) - summary.achieved).cwiseAbs().maxCoeff() < 1e-12);
    iterations.push_back(summary.iterations);
    if (lambda > 0.0) {
      unregularised.Solve(target, &summary0);
      CHECK(summary.distance_to_rest <= summary0.distance_to_rest + 1e-12);
      if (summary.distance_to_rest <= w.norm() + 1e-9) ++nearer;
    }
  }
  std::sort(iterations.begin(), iterations.end());
  WARN("median iterations " << iterations[iterations.size() / 2] << " (lambda " << lambda << ", "
                            << (subset.empty() ? 52 : subset.size()) << " shapes)");
  // The exact solution nearest w0 = 0 is no farther than the weights that made the target.
  if (lambda > 0.0) CHECK(nearer >= trials * 9 / 10);
}

TEST_CASE("facecap: solve round trips from the compact rig", "[facecap]") {
  RoundTrip(JsonRig(), MouthSubset(), 0.0, 60, 1);
  RoundTrip(JsonRig(), MouthSubset(), 1e-3, 60, 2);
  RoundTrip(JsonRig(), {}, 0.0, 30, 3);
  RoundTrip(JsonRig(), {}, 0.1, 30, 4);
}

TEST_CASE("facecap: solve round trips from the GLB", "[facecap]") {
  RoundTrip(GlbRig(), MouthSubset(), 0.0, 60, 5);
  RoundTrip(GlbRig(), MouthSubset(), 1e-3, 60, 6);
  RoundTrip(GlbRig(), {}, 1e-2, 30, 7);
}

TEST_CASE("facecap: symmetric pairs tie the weights", "[facecap]") {
  SolverOptions options;
  options.blendshapes = {"mouthSmileLeft", "mouthSmileRight", "jawOpen", "mouthUpperUpLeft",
                         "mouthUpperUpRight"};
  options.symmetric = {{"mouthSmileLeft", "mouthSmileRight"},
                       {"mouthUpperUpLeft", "mouthUpperUpRight"}};
  options.regularization = 1e-3;
  Result<BlendshapeSolver> solver = BlendshapeSolver::Create(JsonRig(), options);
  REQUIRE(solver.has_value());
  CHECK(solver->num_variables() == 3);
  const FeatureVector target = FeaturesAt(JsonRig(), {{"mouthSmileLeft", 0.6},
                                                      {"mouthSmileRight", 0.6},
                                                      {"jawOpen", 0.25},
                                                      {"mouthUpperUpLeft", 0.3},
                                                      {"mouthUpperUpRight", 0.3}});
  SolverSummary summary = solver->MakeSummary();
  solver->Solve(target, &summary);
  CHECK(summary.reachable);
  const Rig& rig = JsonRig();
  CHECK(summary.weights(FindBlendshape(rig, "mouthSmileLeft")) ==
        summary.weights(FindBlendshape(rig, "mouthSmileRight")));
  CHECK(summary.weights(FindBlendshape(rig, "mouthSmileLeft")) == Approx(0.6).margin(1e-6));
  CHECK(summary.weights(FindBlendshape(rig, "jawOpen")) == Approx(0.25).margin(1e-6));
  CHECK(solver->NamedWeights(summary).size() == 5);
}

TEST_CASE("facecap: an unreachable target gives the closest point and reachable=false",
          "[facecap]") {
  const Rig& rig = JsonRig();
  SolverOptions options;
  options.blendshapes = MouthSubset();
  for (double lambda : {0.0, 1e-3}) {
    options.regularization = lambda;
    BlendshapeSolver solver = *BlendshapeSolver::Create(rig, options);
    SolverSummary summary = solver.MakeSummary();
    const FeatureVector target(60.0, 0.9, 0.05);  // far beyond any smile of this rig
    solver.Solve(target, &summary);
    INFO("achieved " << summary.achieved.transpose() << " residual " << summary.residual);
    CHECK_FALSE(summary.reachable);
    CHECK(summary.residual > 1.0);
    CHECK(summary.termination != SolverTermination::kConverged);
    CHECK(summary.termination != SolverTermination::kDegenerateGeometry);
    // No weight vector of a dense random sample (nor small moves around the answer) is closer.
    Rng rng = MakeRng(11);
    const int k = solver.num_variables();
    Eigen::VectorXd w(rig.blendshapes.size());
    double best_sampled = std::numeric_limits<double>::infinity();
    for (int s = 0; s < 4000; ++s) {
      w.setZero();
      for (int j = 0; j < k; ++j)
        w(FindBlendshape(rig, solver.variable_names()[static_cast<std::size_t>(j)])) =
            Uniform01(rng);
      if (s % 2 == 1) {  // a local perturbation of the answer
        for (int j = 0; j < k; ++j) {
          const int b = FindBlendshape(rig, solver.variable_names()[static_cast<std::size_t>(j)]);
          w(b) = std::clamp(summary.weights(b) + 0.02 * (Uniform01(rng) - 0.5), 0.0, 1.0);
        }
      }
      Result<FeatureVector> f = RigFeatures(rig, w);
      if (!f) continue;
      best_sampled =
          std::min(best_sampled, (*f - target).cwiseQuotient(kDefaultFeatureScale).norm());
    }
    CHECK(summary.residual <= best_sampled + 1e-9);
  }
}

TEST_CASE("facecap: golden problems against SciPy least_squares (trf)", "[facecap]") {
  const Json golden =
      Json::parse(ReadFile(std::string(SMILED_TEST_DATA_DIR) + "/solver_golden.json"));
  if (!golden.contains("facecap")) {
    WARN("no facecap golden problems in the fixture");
    return;
  }
  const Json& fc = golden["facecap"];
  SolverOptions options;
  options.blendshapes = fc["blendshapes"].get<std::vector<std::string>>();
  const std::vector<double> scale = fc["feature_scale"].get<std::vector<double>>();
  options.feature_scale = Eigen::Vector3d(scale[0], scale[1], scale[2]);
  for (double lambda : {0.0, 1e-3}) {
    options.regularization = lambda;
    BlendshapeSolver solver = *BlendshapeSolver::Create(JsonRig(), options);
    SolverSummary summary = solver.MakeSummary();
    for (const Json& problem : fc["problems"]) {
      const std::vector<double> t = problem["target"].get<std::vector<double>>();
      solver.Solve(FeatureVector(t[0], t[1], t[2]), &summary);
      const double scipy = problem["scipy_cost"].get<double>();
      INFO("target " << t[0] << " " << t[1] << " " << t[2] << " ours " << summary.cost << " scipy "
                     << scipy);
      CHECK(summary.cost <= scipy + 1e-9);
    }
  }
}

// ---- issue 20: default rig smiles that look like smiles --------------------------------

// What one level's default smiles measured.
struct SmileFigures {
  double max_angle_diff = 0.0;      // max |angle_L − angle_R|, degrees
  double max_extension_diff = 0.0;  // max |ext_L − ext_R|, IPD
  double max_excluded = 0.0;        // largest antagonist / upper-face weight
  int reachable = 0, total = 0;
  std::array<int, kNumSmileStages> stages{};  // answers per stage index
};

SmileFigures DefaultSmileFigures(const Rig& rig, const std::vector<FeatureVector>& targets) {
  SmileSolver solver = *SmileSolver::Create(rig);
  SolverSummary summary = solver.MakeSummary();
  SmileFigures f;
  for (const FeatureVector& t : targets) {
    f.stages[solver.Solve(t, &summary)]++;
    ++f.total;
    f.reachable += summary.reachable ? 1 : 0;
    const FeatureVector left = *RigFeatures(rig, summary.weights);
    const FeatureVector right = *RigRightFeatures(rig, summary.weights);
    f.max_angle_diff = std::max(f.max_angle_diff, std::abs(left(0) - right(0)));
    f.max_extension_diff = std::max(f.max_extension_diff, std::abs(left(1) - right(1)));
    for (std::size_t b = 0; b < rig.blendshapes.size(); ++b) {
      const ShapeRole role = ClassifyShape(rig.blendshapes[b].name);
      if (role == ShapeRole::kAntagonist || role == ShapeRole::kUpperFace) {
        f.max_excluded = std::max(f.max_excluded, summary.weights(static_cast<Eigen::Index>(b)));
      }
    }
  }
  return f;
}

void CheckDefaultSmiles(const Rig& rig, const char* which) {
  for (const auto& [level, targets] : DemoLevelPoints()) {
    const SmileFigures f = DefaultSmileFigures(rig, targets);
    WARN(which << " " << level << ": reachable " << f.reachable << "/" << f.total
               << ", max |angle_L - angle_R| " << f.max_angle_diff << " deg, max |ext_L - ext_R| "
               << f.max_extension_diff << " IPD, max antagonist/upper-face weight "
               << f.max_excluded << "; stages used " << f.stages[0] << "/" << f.stages[1] << "/"
               << f.stages[2] << "/" << f.stages[3]);
    CHECK(f.reachable == f.total);
    CHECK(f.max_angle_diff <= 1.0);
    CHECK(f.max_extension_diff <= 0.01);
    if (level == "High") CHECK(f.max_excluded <= 0.05);
  }
}

TEST_CASE("facecap: default smiles at every demo level are symmetric (issue 20)", "[facecap]") {
  CheckDefaultSmiles(JsonRig(), "compact");
  CheckDefaultSmiles(GlbRig(), "glb");
}

// Today's explicit-options solve (before issue 20, the HTTP default of POST …/solve): all
// shapes, λ = 1e-3, the left corner only.
SolverOptions AllShapesOptions() {
  SolverOptions o;
  o.regularization = 1e-3;
  return o;
}

TEST_CASE("facecap: default smiles reach every target the all-shapes solve reached (issue 20)",
          "[facecap]") {
  const Rig& rig = JsonRig();
  BlendshapeSolver before = *BlendshapeSolver::Create(rig, AllShapesOptions());
  SmileSolver after = *SmileSolver::Create(rig);
  SolverSummary a = before.MakeSummary(), b = after.MakeSummary();
  int reached_before = 0, reached_after = 0, lost = 0, total = 0;
  std::string lost_list;
  for (double angle = -8.0; angle <= 16.0 + 1e-9; angle += 3.0) {
    for (double ext = 0.34; ext <= 0.52 + 1e-9; ext += 0.03) {
      for (double dental = 0.0; dental <= 0.24 + 1e-9; dental += 0.04) {
        const FeatureVector t(angle, ext, dental);
        before.Solve(t, &a);
        after.Solve(t, &b);
        ++total;
        reached_before += a.reachable ? 1 : 0;
        reached_after += b.reachable ? 1 : 0;
        if (a.reachable && !b.reachable) {
          ++lost;
          if (lost <= 20)
            lost_list += " (" + std::to_string(angle) + "," + std::to_string(ext) + "," +
                         std::to_string(dental) + ": " + std::to_string(b.max_scaled_error) + ")";
        }
      }
    }
  }
  WARN("grid " << total << ": all-shapes reached " << reached_before << ", smile defaults "
               << reached_after << ", lost " << lost << lost_list);
  CHECK(lost == 0);
}

}  // namespace
}  // namespace smiled
