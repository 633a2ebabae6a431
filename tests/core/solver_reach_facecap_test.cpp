// The reach proof of the blendshape solve (BlendshapeSolver::EncloseResiduals /
// ProvablyUnreachable, solver_reach.cpp) on the facecap rigs (facecap_fixture.h): the
// enclosure holds every sampled residual of random boxes and targets (brute force through
// EvaluateResiduals, the residuals the screen reads); SmileSolver answers the same with the
// proof on and off; and the proof fires on the demo smiles whose smile stage is screened out.
#include <algorithm>
#include <cmath>
#include <string>
#include <string_view>
#include <vector>

#include <catch2/catch.hpp>

#include "facecap_fixture.h"
#include "smiled/random.h"
#include "smiled/rig.h"
#include "smiled/smile_defaults.h"
#include "smiled/solver.h"

namespace smiled {
namespace {

using test::DemoLevelPoints;
using test::GlbRig;
using test::JsonRig;

// The compact rig with a corrective (jawOpen × mouthSmileLeft moving the lips and both
// corners), so the enclosure's product terms are exercised too.
const Rig& CorrectiveRig() {
  static const Rig rig = [] {
    Rig r = JsonRig();
    CorrectiveShape c;
    c.name = "jawOpen+mouthSmileLeft";
    c.shape_a = FindBlendshape(r, "jawOpen");
    c.shape_b = FindBlendshape(r, "mouthSmileLeft");
    REQUIRE(c.shape_a >= 0);
    REQUIRE(c.shape_b >= 0);
    c.deltas = Eigen::Matrix3Xd::Zero(3, r.neutral.cols());
    Rng rng = MakeRng(3);
    for (std::string_view p : {kUpperLip, kLowerLip, kMouthCornerLeft, kMouthCornerRight}) {
      const int i = FindControlPoint(r, p);
      REQUIRE(i >= 0);
      for (int a = 0; a < 3; ++a) c.deltas(a, i) = 0.6 * (Uniform01(rng) - 0.5);
    }
    r.correctives.push_back(c);
    REQUIRE(ValidateRig(r).ok());
    return r;
  }();
  return rig;
}

FeatureVector RandomTarget(Rng& rng) {
  return FeatureVector(-25.0 + 60.0 * Uniform01(rng), 0.25 + 0.4 * Uniform01(rng),
                       0.35 * Uniform01(rng));
}

// Every stage solver of the default smile solve: random sub-boxes (some of them points, some
// the whole box) and targets; each sampled residual lies in the enclosure, and a point box's
// enclosure is tight around its residuals.
void CheckSound(const Rig& rig, const char* which, std::uint64_t seed) {
  SmileSolver smile = *SmileSolver::Create(rig);
  Rng rng = MakeRng(seed);
  int boxes = 0, samples = 0;
  for (const SmileSolver::Stage& stage : smile.stages()) {
    const BlendshapeSolver& solver = stage.solver;
    const Eigen::Index k = solver.num_variables();
    Eigen::VectorXd lower(k), upper(k), z(k), r;
    for (int trial = 0; trial < 60; ++trial) {
      const int kind = trial % 6;  // 0: whole box, 1: a point, else random sub-boxes
      for (Eigen::Index j = 0; j < k; ++j) {
        const double lo = solver.lower_bounds()(j), hi = solver.upper_bounds()(j);
        double a = lo + (hi - lo) * Uniform01(rng), b = lo + (hi - lo) * Uniform01(rng);
        if (kind == 0) a = lo, b = hi;
        if (kind == 1) b = a;
        lower(j) = std::min(a, b);
        upper(j) = std::max(a, b);
      }
      const FeatureVector target = RandomTarget(rng);
      SideTargets sides;
      if (trial % 4 == 3) sides.right = CornerTarget{10.0 * Uniform01(rng), 0.4};
      BlendshapeSolver::ResidualEnclosure e;
      REQUIRE(solver.EncloseResiduals(target, sides, lower, upper, &e));
      ++boxes;
      for (int s = 0; s < 300; ++s) {
        for (Eigen::Index j = 0; j < k; ++j) {
          const double u = Uniform01(rng);
          // Half the samples at vertices of the box, where the extremes of the linear
          // parts are.
          z(j) =
              s % 2 == 0 ? (u < 0.5 ? lower(j) : upper(j)) : lower(j) + (upper(j) - lower(j)) * u;
        }
        if (!solver.EvaluateResiduals(z, target, &r, nullptr, sides)) continue;
        ++samples;
        for (int i = 0; i < solver.num_residuals(); ++i) {
          const auto ui = static_cast<std::size_t>(i);
          INFO(which << " stage " << SmileStageName(stage.stage) << " residual " << i << " = "
                     << r(i) << " enclosure [" << e.lower[ui] << ", " << e.upper[ui] << "]");
          CHECK(e.lower[ui] <= r(i));
          CHECK(r(i) <= e.upper[ui]);
          if (kind == 1) CHECK(e.upper[ui] - e.lower[ui] <= 1e-6);
        }
      }
    }
  }
  WARN(which << ": " << boxes << " boxes, " << samples << " sampled residual vectors");
  CHECK(samples > boxes * 200);
}

TEST_CASE("solver_reach: the enclosure holds every sampled residual", "[facecap]") {
  CheckSound(JsonRig(), "compact", 1);
  CheckSound(GlbRig(), "glb", 2);
  CheckSound(CorrectiveRig(), "compact + corrective", 3);
}

// Targets met by a point of the box (many of its weights at a bound, where the image's
// boundary is), and moved by up to 0.9 reachable_tolerance per residual: the proof must
// never rule them out.
void CheckReachedNotRuledOut(const Rig& rig, const char* which, std::uint64_t seed) {
  SmileSolver smile = *SmileSolver::Create(rig);
  Rng rng = MakeRng(seed);
  int checked = 0;
  for (const SmileSolver::Stage& stage : smile.stages()) {
    const BlendshapeSolver& solver = stage.solver;
    const Eigen::Index k = solver.num_variables();
    const double tol = SolverOptions{}.reachable_tolerance;
    Eigen::VectorXd z(k), r;
    for (int trial = 0; trial < 300; ++trial) {
      for (Eigen::Index j = 0; j < k; ++j) {
        const double lo = solver.lower_bounds()(j), hi = solver.upper_bounds()(j);
        const double u = Uniform01(rng);
        z(j) = u < 0.3 ? lo : (u < 0.6 ? hi : lo + (hi - lo) * Uniform01(rng));
      }
      // The features at z: the residuals of a zero target, unscaled (weights 1).
      if (!solver.EvaluateResiduals(z, FeatureVector::Zero(), &r, nullptr,
                                    SideTargets{CornerTarget{}, CornerTarget{}})) {
        continue;
      }
      Eigen::VectorXd f(r.size());
      for (Eigen::Index i = 0; i < r.size(); ++i) {
        const double scale = kDefaultFeatureScale(i < 3 ? i : i - 3);
        f(i) = r(i) * scale + 0.9 * tol * scale * (2.0 * Uniform01(rng) - 1.0);
      }
      const FeatureVector target(f(0), f(1), f(2));
      SideTargets sides;
      if (solver.num_residuals() == 5) sides.right = CornerTarget{f(3), f(4)};
      INFO(which << " stage " << SmileStageName(stage.stage) << " z " << z.transpose());
      REQUIRE(solver.EvaluateResiduals(z, target, &r, nullptr, sides));
      CHECK(r.cwiseAbs().maxCoeff() <= tol);
      CHECK_FALSE(solver.ProvablyUnreachable(target, sides));
      ++checked;
    }
  }
  WARN(which << ": " << checked << " reached targets checked");
  CHECK(checked > 500);
}

TEST_CASE("solver_reach: targets the box reaches are never ruled out", "[facecap]") {
  CheckReachedNotRuledOut(JsonRig(), "compact", 4);
  CheckReachedNotRuledOut(GlbRig(), "glb", 5);
  CheckReachedNotRuledOut(CorrectiveRig(), "compact + corrective", 6);
}

TEST_CASE("solver_reach: no enclosure when a variable moves a pupil", "[facecap]") {
  Rig rig = JsonRig();
  const int b = FindBlendshape(rig, "jawOpen");
  REQUIRE(b >= 0);
  rig.blendshapes[static_cast<std::size_t>(b)].deltas(0, FindControlPoint(rig, kPupilLeft)) = 0.1;
  SolverOptions options;
  options.blendshapes = {"jawOpen", "mouthSmileLeft"};
  BlendshapeSolver solver = *BlendshapeSolver::Create(rig, options);
  BlendshapeSolver::ResidualEnclosure e;
  CHECK_FALSE(solver.EncloseResiduals(FeatureVector(5.0, 0.4, 0.1), {}, solver.lower_bounds(),
                                      solver.upper_bounds(), &e));
  CHECK_FALSE(solver.ProvablyUnreachable(FeatureVector(90.0, 5.0, 3.0)));
  options.blendshapes = {"mouthSmileLeft"};  // the pupil stays put: a far target is proven
  BlendshapeSolver fixed = *BlendshapeSolver::Create(rig, options);
  CHECK(fixed.ProvablyUnreachable(FeatureVector(90.0, 5.0, 3.0)));
  CHECK_FALSE(fixed.ProvablyUnreachable(FeatureVector(std::nan(""), 0.4, 0.1)));
}

// The demo smiles of every level and random targets, solved with the proof on and off.
void CheckSameAnswers(const Rig& rig, const char* which) {
  std::vector<FeatureVector> targets;
  for (const auto& [level, points] : DemoLevelPoints()) {
    targets.insert(targets.end(), points.begin(), points.end());
  }
  Rng rng = MakeRng(17);
  for (int i = 0; i < 200; ++i) targets.push_back(RandomTarget(rng));
  SmileSolver on = *SmileSolver::Create(rig);
  SmileSolver off = *SmileSolver::Create(rig);
  off.set_reach_proof(false);
  SolverSummary a = on.MakeSummary(), b = off.MakeSummary();
  int differ = 0;
  for (const FeatureVector& t : targets) {
    const std::size_t sa = on.Solve(t, &a);
    const std::size_t sb = off.Solve(t, &b);
    INFO(which << " target " << t.transpose());
    CHECK(sa == sb);
    CHECK(a.reachable == b.reachable);
    CHECK(a.termination == b.termination);
    CHECK(std::abs(a.residual - b.residual) <= 1e-12);
    CHECK((a.weights - b.weights).cwiseAbs().maxCoeff() <= 1e-12);
    CHECK((a.achieved - b.achieved).cwiseAbs().maxCoeff() <= 1e-12);
    differ += a.weights == b.weights && a.residual == b.residual ? 0 : 1;
  }
  WARN(which << ": " << targets.size() << " targets, " << on.stages_skipped()
             << " stages skipped by the proof, " << differ << " answers not bit-identical");
  CHECK(on.stages_skipped() > 0);
  CHECK(off.stages_skipped() == 0);
}

TEST_CASE("solver_reach: smile answers are the same with the proof on and off", "[facecap]") {
  CheckSameAnswers(JsonRig(), "compact");
  CheckSameAnswers(GlbRig(), "glb");
}

// facecap less cheekPuff: the last stage then adds only shapes that move no feature point
// (brows, eyes, nose), so it is left out. A target no stage reaches is answered by the
// antagonist stage, not under the name "all" with the same weights, and those shapes are at 0.
TEST_CASE("solver_reach: a stage that adds only shapes the fit cannot see is left out",
          "[facecap]") {
  Rig rig = JsonRig();
  const int puff = FindBlendshape(rig, "cheekPuff");
  REQUIRE(puff >= 0);
  const SmileSolver full = *SmileSolver::Create(rig);
  REQUIRE(full.stages().size() == 4);
  rig.blendshapes.erase(rig.blendshapes.begin() + puff);
  SmileSolver smile = *SmileSolver::Create(rig);
  REQUIRE(smile.stages().size() == 3);
  CHECK(smile.stages().back().stage == SmileStage::kAntagonists);
  const int brow = FindBlendshape(rig, "browInnerUp");
  REQUIRE(brow >= 0);
  SolverSummary s = smile.MakeSummary();
  int unreachable = 0;
  Rng rng = MakeRng(29);
  for (int i = 0; i < 60; ++i) {
    const FeatureVector t(-40.0 + 100.0 * Uniform01(rng), 0.1 + 0.8 * Uniform01(rng),
                          0.6 * Uniform01(rng));
    const std::size_t stage = smile.Solve(t, &s);
    INFO("target " << t.transpose());
    CHECK(stage < smile.stages().size());
    CHECK(s.weights(brow) == 0.0);
    unreachable += s.reachable ? 0 : 1;
  }
  CHECK(unreachable > 0);
}

// The default smile solve of far targets, the last stage's too: the shapes that move no
// feature point (brows, eyes, nose; their Left/Right pairs coupled in the rest cost) come back
// at their rest weight 0, not where a start left them (eyeBlinkLeft 0.632, 0.5 at the box
// centre): a pair of them is dead as a pair.
TEST_CASE("solver_reach: upper-face shapes stay at rest in far smile solves", "[facecap]") {
  const Rig rig = JsonRig();
  std::vector<int> dead;
  for (std::size_t b = 0; b < rig.blendshapes.size(); ++b) {
    bool moves = false;
    for (std::string_view p :
         {kUpperLip, kLowerLip, kMouthCornerLeft, kMouthCornerRight, kPupilLeft, kPupilRight}) {
      const int i = FindControlPoint(rig, p);
      moves = moves || (i >= 0 && !rig.blendshapes[b].deltas.col(i).isZero(0.0));
    }
    if (!moves) dead.push_back(static_cast<int>(b));
  }
  REQUIRE(dead.size() >= 20);
  SmileSolver smile = *SmileSolver::Create(rig);
  SolverSummary s = smile.MakeSummary();
  std::vector<FeatureVector> targets = {FeatureVector(-24.6839, 0.6948, 0.4370),
                                        FeatureVector(-89.0, 0.0, 0.0),
                                        FeatureVector(-89.0, 0.0, 2.0)};
  Rng rng = MakeRng(31);
  for (int i = 0; i < 40; ++i) {
    targets.emplace_back(-90.0 + 180.0 * Uniform01(rng), 1.2 * Uniform01(rng),
                         2.0 * Uniform01(rng));
  }
  int last_stage = 0;
  for (const FeatureVector& t : targets) {
    const std::size_t stage = smile.Solve(t, &s);
    last_stage += stage + 1 == smile.stages().size() ? 1 : 0;
    INFO("target " << t.transpose() << " stage " << stage);
    for (const int b : dead) CHECK(s.weights(b) == 0.0);
  }
  CHECK(last_stage > 0);
  // Setting those pairs to rest must not cost the fit: (-75, 0, 1) came back at residual
  // 0.1735631 (step_tolerance) before they were, and the same weights with the upper-face
  // shapes at 0 have the same features (checked by an independent feature evaluation). When
  // the pairs were left out of the fit's escape moves it ended at 0.1768606 (max_iterations).
  smile.Solve(FeatureVector(-75.0, 0.0, 1.0), &s);
  CHECK(s.residual <= 0.1735631);
  CHECK(s.termination != SolverTermination::kMaxIterations);
  for (const int b : dead) CHECK(s.weights(b) == 0.0);
}

// The proof's record (SmileSolver::ReachProofDue): the demo's High smiles, four times over,
// solved proving every time and as the record says. The mouth stage's proof never fires on
// them, so after its trial it runs one time in kProofRecheck; the smile stage's fires often
// and keeps running. The answers are bit-identical: a skipped proof only costs its screen.
void CheckProofRecord(const Rig& rig, const char* which) {
  std::vector<FeatureVector> high;
  for (const auto& [level, points] : DemoLevelPoints()) {
    if (level == "High") high = points;
  }
  REQUIRE(high.size() >= 32);
  SmileSolver adaptive = *SmileSolver::Create(rig);
  SmileSolver always = *SmileSolver::Create(rig);
  always.set_reach_proof_always(true);
  SolverSummary a = adaptive.MakeSummary(), b = always.MakeSummary();
  std::size_t targets = 0;
  for (int pass = 0; pass < 4; ++pass) {
    for (const FeatureVector& t : high) {
      const std::size_t sa = adaptive.Solve(t, &a);
      const std::size_t sb = always.Solve(t, &b);
      INFO(which << " pass " << pass << " target " << t.transpose());
      CHECK(sa == sb);
      CHECK(a.termination == b.termination);
      CHECK(a.iterations == b.iterations);
      CHECK(a.weights == b.weights);
      CHECK(a.achieved == b.achieved);
      CHECK(a.residual == b.residual);
      ++targets;
    }
  }
  WARN(which << ": " << targets << " High targets; proofs run " << adaptive.proofs_run()
             << " by the record, " << always.proofs_run() << " always; stages skipped "
             << adaptive.stages_skipped() << " and " << always.stages_skipped());
  // The mouth stage's proofs (one per target the smile stage does not reach) mostly spared.
  CHECK(adaptive.proofs_run() < always.proofs_run());
  CHECK(always.proofs_run() - adaptive.proofs_run() >=
        (always.proofs_run() - targets) * 3 / 4 - SmileSolver::kProofTrial);
  CHECK(adaptive.stages_skipped() > 0);
  CHECK(adaptive.stages_skipped() <= always.stages_skipped());
}

TEST_CASE("solver_reach: a stage whose proof does not fire is proven rarely, same answers",
          "[facecap]") {
  CheckProofRecord(JsonRig(), "compact");
  CheckProofRecord(GlbRig(), "glb");
}

// Per demo level: the smile stages the screen rules out, and those of them the proof rules
// out first (never one the screen would have used).
void CheckFires(const Rig& rig, const char* which) {
  SmileSolver smile = *SmileSolver::Create(rig);
  REQUIRE(smile.stages().size() > 1);
  BlendshapeSolver screen = smile.stages().front().solver;
  SolverSummary summary = screen.MakeSummary();
  for (const auto& [level, points] : DemoLevelPoints()) {
    int screened_out = 0, proven = 0;
    for (const FeatureVector& t : points) {
      screen.Solve(t, SideTargets{}, &summary, SolveEffort::kScreen);
      const bool fired = screen.ProvablyUnreachable(t);
      screened_out += summary.reachable ? 0 : 1;
      proven += fired ? 1 : 0;
      INFO(which << " " << level << " target " << t.transpose());
      if (fired) CHECK_FALSE(summary.reachable);
    }
    WARN(which << " " << level << ": smile stage screened out on " << screened_out << "/"
               << points.size() << ", proven unreachable on " << proven);
    if (level == "High") {
      // The runtime call's level: the proof must carry a real share of the screen's work.
      CHECK(screened_out > 0);
      CHECK(2 * proven >= screened_out);
    }
  }
}

TEST_CASE("solver_reach: the proof fires on the demo smiles the screen rules out", "[facecap]") {
  CheckFires(JsonRig(), "compact");
  CheckFires(GlbRig(), "glb");
}

}  // namespace
}  // namespace smiled
