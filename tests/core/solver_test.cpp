// Tests of the blendshape solve (DESIGN §5) on a synthetic rig (tests/data, written by
// tests/golden/make_solver_golden.py): Jacobian, exactness, regularisation, bounds, ties,
// golden costs from SciPy, determinism, errors, and no allocation in Solve().
//
// Eigen's malloc guard must be on in this translation unit (and is in solver.cpp).
#define EIGEN_RUNTIME_NO_MALLOC
#include <Eigen/Core>
#include <Eigen/Dense>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <new>
#include <sstream>
#include <string>
#include <vector>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "rest_walks.h"
#include "smiled/features.h"
#include "smiled/random.h"
#include "smiled/rig.h"
#include "smiled/rig_io.h"
#include "smiled/smile_defaults.h"
#include "smiled/solver.h"

// Counting global operator new (not under ASan, which owns the allocator): Solve() must not
// call it either (std::vector, std::string ...), not only Eigen's aligned_malloc.
#if !defined(__SANITIZE_ADDRESS__)
// GCC pairs the builtin operator new with free() once these are inlined; they are a pair.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
namespace {
std::atomic<long> g_allocations{0};
}
void* operator new(std::size_t size) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#define SMILED_COUNT_ALLOCATIONS 1
#endif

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

const Rig& SyntheticRig() {
  static const Rig rig = [] {
    Result<Rig> r =
        ParseCompactRig(ReadFile(std::string(SMILED_TEST_DATA_DIR) + "/solver_synthetic_rig.json"));
    REQUIRE(r.has_value());
    return *r;
  }();
  return rig;
}

FeatureVector FeaturesOf(const Rig& rig, const Eigen::VectorXd& w) {
  Result<FeatureVector> f = RigFeatures(rig, w);
  REQUIRE(f.has_value());
  return *f;
}

TEST_CASE("solver: residual Jacobian equals central finite differences", "[solver]") {
  const Rig& rig = SyntheticRig();
  SolverOptions options;
  options.feature_weights = Eigen::Vector3d(1.0, 2.0, 0.5);
  SECTION("all shapes, with the corrective") {}
  SECTION("tied pair") { options.symmetric = {{"mouthSmileLeft", "mouthSmileRight"}}; }
  SECTION("subset") { options.blendshapes = {"jawOpen", "mouthSmileLeft", "eyeShiftLeft"}; }
  Result<BlendshapeSolver> solver = BlendshapeSolver::Create(rig, options);
  REQUIRE(solver.has_value());
  const int k = solver->num_variables();
  Rng rng = MakeRng(3);
  const FeatureVector target(5.0, 0.4, 0.1);
  for (int trial = 0; trial < 50; ++trial) {
    Eigen::VectorXd z(k);
    for (int j = 0; j < k; ++j) z(j) = Uniform01(rng);
    Eigen::VectorXd r;
    Eigen::MatrixXd jac;
    REQUIRE(solver->EvaluateResiduals(z, target, &r, &jac));
    Eigen::MatrixXd numeric(3, k);
    const double h = 1e-6;
    for (int j = 0; j < k; ++j) {
      Eigen::VectorXd zp = z, zm = z;
      zp(j) += h;
      zm(j) -= h;
      Eigen::VectorXd rp, rm;
      REQUIRE(solver->EvaluateResiduals(zp, target, &rp, nullptr));
      REQUIRE(solver->EvaluateResiduals(zm, target, &rm, nullptr));
      numeric.col(j) = (rp - rm) / (2 * h);
    }
    INFO("analytic\n" << jac << "\nnumeric\n" << numeric);
    CHECK((jac - numeric).cwiseAbs().maxCoeff() < 1e-6 * (1.0 + numeric.cwiseAbs().maxCoeff()));
  }
}

// Issue 17: with no shape moving a pupil the solver evaluates in a fixed frame (the mouth
// points alone). Oracle: the general evaluation of the same rig with the pupil-moving shape
// active but at 0, and central finite differences.
TEST_CASE("solver: the fixed-frame evaluation equals the moving-frame one (issue 17)", "[solver]") {
  const Rig& rig = SyntheticRig();
  std::vector<std::string> mouth_only;
  for (const Blendshape& b : rig.blendshapes) {
    if (b.name != "eyeShiftLeft") mouth_only.push_back(b.name);
  }
  const bool both = GENERATE(false, true);
  SolverOptions moving_options;
  moving_options.both_corners = both;
  moving_options.feature_weights = Eigen::Vector3d(1.0, 2.0, 0.5);
  SolverOptions fixed_options = moving_options;
  fixed_options.blendshapes = mouth_only;
  const BlendshapeSolver moving = *BlendshapeSolver::Create(rig, moving_options);
  const BlendshapeSolver fixed = *BlendshapeSolver::Create(rig, fixed_options);
  const int k = fixed.num_variables();
  REQUIRE(moving.num_variables() == k + 1);
  const auto eye = static_cast<int>(
      std::find(moving.variable_names().begin(), moving.variable_names().end(), "eyeShiftLeft") -
      moving.variable_names().begin());
  REQUIRE(eye < k + 1);
  Rng rng = MakeRng(17);
  const FeatureVector target(4.0, 0.42, 0.1);
  const SideTargets sides{std::nullopt, CornerTarget{3.0, 0.41}};
  for (int trial = 0; trial < 30; ++trial) {
    Eigen::VectorXd z(k), zm = Eigen::VectorXd::Zero(k + 1);
    for (int j = 0; j < k; ++j) z(j) = Uniform01(rng);
    zm.head(eye) = z.head(eye);
    zm.tail(k - eye) = z.tail(k - eye);
    Eigen::VectorXd r, rm;
    Eigen::MatrixXd jac, jm;
    REQUIRE(fixed.EvaluateResiduals(z, target, &r, &jac, sides));
    REQUIRE(moving.EvaluateResiduals(zm, target, &rm, &jm, sides));
    REQUIRE(r.size() == (both ? 5 : 3));
    CHECK((r - rm).cwiseAbs().maxCoeff() <= 1e-12 * (1.0 + rm.cwiseAbs().maxCoeff()));
    Eigen::MatrixXd jm_mouth(jm.rows(), k);
    jm_mouth << jm.leftCols(eye), jm.rightCols(k - eye);
    INFO("fixed\n" << jac << "\nmoving\n" << jm_mouth);
    CHECK((jac - jm_mouth).cwiseAbs().maxCoeff() <= 1e-12 * (1.0 + jm.cwiseAbs().maxCoeff()));
    Eigen::MatrixXd numeric(r.size(), k);
    const double h = 1e-6;
    for (int j = 0; j < k; ++j) {
      Eigen::VectorXd zp = z, zn = z, rp, rn;
      zp(j) += h;
      zn(j) -= h;
      REQUIRE(fixed.EvaluateResiduals(zp, target, &rp, nullptr, sides));
      REQUIRE(fixed.EvaluateResiduals(zn, target, &rn, nullptr, sides));
      numeric.col(j) = (rp - rn) / (2 * h);
    }
    CHECK((jac - numeric).cwiseAbs().maxCoeff() < 1e-6 * (1.0 + numeric.cwiseAbs().maxCoeff()));
  }
}

TEST_CASE("solver: reachable targets are met exactly whatever lambda is", "[solver]") {
  const Rig& rig = SyntheticRig();
  Rng rng = MakeRng(5);
  for (double lambda : {0.0, 1e-6, 1e-2, 1.0, 100.0}) {
    SolverOptions options;
    options.regularization = lambda;
    BlendshapeSolver solver = *BlendshapeSolver::Create(rig, options);
    SolverSummary summary = solver.MakeSummary();
    for (int t = 0; t < 40; ++t) {
      Eigen::VectorXd w(rig.blendshapes.size());
      for (Eigen::Index b = 0; b < w.size(); ++b) w(b) = Uniform01(rng);
      const FeatureVector target = FeaturesOf(rig, w);
      solver.Solve(target, &summary);
      INFO("lambda " << lambda << " trial " << t << " " << summary.message);
      CHECK(summary.reachable);
      CHECK(summary.termination == SolverTermination::kConverged);
      CHECK(
          ((summary.achieved - target).cwiseQuotient(kDefaultFeatureScale)).cwiseAbs().maxCoeff() <=
          1e-9);
      CHECK((FeaturesOf(rig, summary.weights) - summary.achieved).cwiseAbs().maxCoeff() < 1e-12);
      if (lambda > 0) CHECK(summary.distance_to_rest <= w.norm() + 0.05);
    }
  }
}

TEST_CASE("solver: lambda picks the exact solution nearest w0", "[solver]") {
  const Rig& rig = SyntheticRig();
  SolverOptions options;
  options.blendshapes = {"mouthSmileLeft", "mouthStretchLeft", "mouthFrownLeft", "jawOpen",
                         "mouthUpperUpLeft"};
  Eigen::VectorXd w = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(rig.blendshapes.size()));
  w(FindBlendshape(rig, "mouthSmileLeft")) = 0.5;
  w(FindBlendshape(rig, "jawOpen")) = 0.3;
  w(FindBlendshape(rig, "mouthStretchLeft")) = 0.2;
  const FeatureVector target = FeaturesOf(rig, w);
  // w0 = the generating weights: the nearest exact solution is w0 itself.
  options.rest_weights = {{"mouthSmileLeft", 0.5}, {"jawOpen", 0.3}, {"mouthStretchLeft", 0.2}};
  options.regularization = 1e-3;
  BlendshapeSolver solver = *BlendshapeSolver::Create(rig, options);
  SolverSummary summary = solver.MakeSummary();
  solver.Solve(target, &summary);
  CHECK(summary.reachable);
  CHECK(summary.distance_to_rest < 1e-6);
  // Another w0: still exact, and nearer to that w0 than the unregularised answer.
  options.rest_weights = {{"mouthFrownLeft", 0.4}, {"mouthUpperUpLeft", 0.6}};
  BlendshapeSolver toward = *BlendshapeSolver::Create(rig, options);
  options.regularization = 0.0;
  BlendshapeSolver plain = *BlendshapeSolver::Create(rig, options);
  SolverSummary a = toward.MakeSummary(), b = plain.MakeSummary();
  toward.Solve(target, &a);
  plain.Solve(target, &b);
  CHECK(a.reachable);
  CHECK(b.reachable);
  CHECK(a.distance_to_rest <= b.distance_to_rest + 1e-12);
  // First-order optimality on the solution manifold: moving along the null space of the
  // feature Jacobian (restricted to free variables) does not reduce the distance.
  const int k = toward.num_variables();
  Eigen::VectorXd z(k);
  for (int j = 0; j < k; ++j)
    z(j) = a.weights(FindBlendshape(rig, toward.variable_names()[static_cast<std::size_t>(j)]));
  Eigen::VectorXd r;
  Eigen::MatrixXd jac;
  REQUIRE(toward.EvaluateResiduals(z, target, &r, &jac));
  Eigen::VectorXd z0 = Eigen::VectorXd::Zero(k);
  for (int j = 0; j < k; ++j) {
    const std::string& n = toward.variable_names()[static_cast<std::size_t>(j)];
    if (n == "mouthFrownLeft") z0(j) = 0.4;
    if (n == "mouthUpperUpLeft") z0(j) = 0.6;
  }
  Eigen::VectorXd g = z - z0;
  for (int j = 0; j < k; ++j) {
    if (z(j) <= 1e-12 || z(j) >= 1 - 1e-12) {  // at a bound: drop the variable
      g(j) = 0;
      jac.col(j).setZero();
    }
  }
  // Project g on the null space of jac: g − Jᵀ(JJᵀ)⁺Jg.
  const Eigen::MatrixXd jjt = jac * jac.transpose();
  const Eigen::VectorXd proj =
      g - jac.transpose() * jjt.completeOrthogonalDecomposition().solve(jac * g);
  CHECK(proj.norm() < 1e-5);
}

// The linearised rest problem at z (issue 17's oracle): min (x − z0)ᵀ D (x − z0) + xᵀ L x
// (solver.h's Q: D the rest costs, L the coupling) over the box with J x = J z, by brute force over
// every assignment of each variable to its lower bound, its upper bound or free (3^k), each an
// equality-constrained quadratic solved through its KKT system.
double LinearisedRestMinimum(const Eigen::MatrixXd& jac, const Eigen::MatrixXd& d,
                             const Eigen::MatrixXd& l, const Eigen::VectorXd& z,
                             const Eigen::VectorXd& z0, const Eigen::VectorXd& lower,
                             const Eigen::VectorXd& upper) {
  const Eigen::Index k = z.size(), m = jac.rows();
  const Eigen::VectorXd c = jac * z;
  const Eigen::MatrixXd h = d + l;
  double best = std::numeric_limits<double>::infinity();
  long combos = 1;
  for (Eigen::Index j = 0; j < k; ++j) combos *= 3;
  for (long code = 0; code < combos; ++code) {
    Eigen::VectorXd x = z0;
    std::vector<Eigen::Index> free;
    long rest = code;
    for (Eigen::Index j = 0; j < k; ++j, rest /= 3) {
      if (rest % 3 == 0) x(j) = lower(j);
      if (rest % 3 == 1) x(j) = upper(j);
      if (rest % 3 == 2) {
        free.push_back(j);
        x(j) = 0.0;
      }
    }
    // [H_FF J_Fᵀ; J_F 0] [x_F; y] = [(D z0)_F − H_FN x_N; c − J_N x_N], H = D + L.
    const auto nf = static_cast<Eigen::Index>(free.size());
    Eigen::MatrixXd kkt = Eigen::MatrixXd::Zero(nf + m, nf + m);
    Eigen::VectorXd rhs(nf + m);
    const Eigen::VectorXd dz0 = d * z0, hx = h * x;
    for (Eigen::Index i = 0; i < nf; ++i) {
      const Eigen::Index fi = free[static_cast<std::size_t>(i)];
      for (Eigen::Index o = 0; o < nf; ++o) kkt(i, o) = h(fi, free[static_cast<std::size_t>(o)]);
      kkt.block(nf, i, m, 1) = jac.col(fi);
      kkt.block(i, nf, 1, m) = jac.col(fi).transpose();
      rhs(i) = dz0(fi) - hx(fi);
    }
    rhs.tail(m) = c - jac * x;
    const Eigen::VectorXd sol = kkt.completeOrthogonalDecomposition().solve(rhs);
    for (Eigen::Index i = 0; i < nf; ++i) x(free[static_cast<std::size_t>(i)]) = sol(i);
    const double scale = 1.0 + c.cwiseAbs().maxCoeff();
    if ((jac * x - c).cwiseAbs().maxCoeff() > 1e-9 * scale) continue;
    if ((x - lower).minCoeff() < -1e-12 || (upper - x).minCoeff() < -1e-12) continue;
    best = std::min(best, (x - z0).dot(d * (x - z0)) + x.dot(l * x));
  }
  return best;
}

namespace {

// A rest pose inside the box: each shape at U(0, 1) with probability `share`, else 0, added
// to options->rest_weights (the shapes at 0 are the default rest).
Eigen::VectorXd RandomRestPose(const Rig& rig, double share, Rng* rng, SolverOptions* options) {
  Eigen::VectorXd w0 = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(rig.blendshapes.size()));
  for (Eigen::Index b = 0; b < w0.size(); ++b) {
    w0(b) = Uniform01(*rng) < share ? Uniform01(*rng) : 0.0;
    if (w0(b) != 0.0)
      options->rest_weights.emplace_back(rig.blendshapes[static_cast<std::size_t>(b)].name, w0(b));
  }
  return w0;
}

}  // namespace

TEST_CASE("solver: the rest phase's active set releases bounds (issue 17)", "[solver]") {
  // Against the add-only active set (rest_release = false, the solve before issue 17): the
  // same exact fit and weights in the box; and against brute force: no feasible descent of
  // the linearised rest problem at the answer (a first-order stationary point of Q on the
  // exact solutions). Q itself may differ both ways: the rest problem is not convex (here the
  // eye shape moves the facial frame), the old walk, cut at every bound, sometimes creeps
  // for some 250 iterations to a neighbouring stationary point a little lower (measured: at
  // most 7.3e-8 of 1 + Q, on 2 of these 60 targets), and as often stops above the new answer.
  // The facecap all-52 case of the benchmark holds Q to 1e-9 (solver_rest_facecap_test.cpp).
  const Rig& rig = SyntheticRig();
  const auto n = static_cast<Eigen::Index>(rig.blendshapes.size());
  Rng rng = MakeRng(17);
  test::RestTally tally;
  double max_gap = 0.0;
  for (int trial = 0; trial < 60; ++trial) {
    SolverOptions options;
    options.regularization = 1e-3;
    const Eigen::VectorXd w0 = trial % 2 == 1
                                   ? RandomRestPose(rig, 0.3, &rng, &options)
                                   : Eigen::VectorXd(Eigen::VectorXd::Zero(n));  // half in the box
    test::RestWalks walks(rig, options);
    const SolverSummary &a = walks.a, &b = walks.b;
    Eigen::VectorXd w(n);
    for (Eigen::Index j = 0; j < n; ++j) w(j) = Uniform01(rng) < 0.5 ? Uniform01(rng) : 0.0;
    const FeatureVector target = FeaturesOf(rig, w);
    REQUIRE(walks.Solve(target, "trial " + std::to_string(trial)));
    INFO("trial " << trial);
    BlendshapeSolver& solver = walks.solver;
    const double qa = (a.weights - w0).squaredNorm(), qb = (b.weights - w0).squaredNorm();
    CHECK(qa <= qb + 1e-6 * (1.0 + qb));
    tally.Add(qa, qb);
    // The oracle at the answer (variables = shapes here: no ties).
    Eigen::VectorXd r;
    Eigen::MatrixXd jac;
    REQUIRE(solver.EvaluateResiduals(a.weights, target, &r, &jac));
    const double qmin =
        LinearisedRestMinimum(jac, Eigen::MatrixXd::Identity(n, n), Eigen::MatrixXd::Zero(n, n),
                              a.weights, w0, solver.lower_bounds(), solver.upper_bounds());
    CHECK(qmin >= qa - 1e-9 * (1.0 + qa));
    max_gap = std::max(max_gap, (qa - qmin) / (1.0 + qa));
  }
  WARN("dQ / (1 + Q) against the add-only active set: up to "
       << tally.max_rise << " higher (" << tally.higher << " of 60 by > 1e-9), " << tally.max_fall
       << " lower (" << tally.lower << "); max linearised gap " << max_gap);
}

TEST_CASE("solver: per-shape bounds and symmetric ties hold", "[solver]") {
  const Rig& rig = SyntheticRig();
  SolverOptions options;
  options.symmetric = {{"mouthSmileLeft", "mouthSmileRight"}};
  options.bounds = {
      {"jawOpen", 0.1, 0.2}, {"mouthSmileLeft", 0.0, 0.7}, {"mouthSmileRight", 0.2, 1.0}};
  BlendshapeSolver solver = *BlendshapeSolver::Create(rig, options);
  CHECK(solver.num_variables() == static_cast<int>(rig.blendshapes.size()) - 1);
  SolverSummary summary = solver.MakeSummary();
  Rng rng = MakeRng(9);
  for (int t = 0; t < 30; ++t) {
    const FeatureVector target(UniformReal(rng, -20, 30), UniformReal(rng, 0.2, 0.6),
                               UniformReal(rng, 0, 0.8));
    solver.Solve(target, &summary);
    const double jaw = summary.weights(FindBlendshape(rig, "jawOpen"));
    const double sl = summary.weights(FindBlendshape(rig, "mouthSmileLeft"));
    const double sr = summary.weights(FindBlendshape(rig, "mouthSmileRight"));
    CHECK(jaw >= 0.1);
    CHECK(jaw <= 0.2);
    CHECK(sl == sr);
    CHECK(sl >= 0.2);
    CHECK(sl <= 0.7);
  }
}

TEST_CASE("solver: unreachable targets give the closest point and reachable=false", "[solver]") {
  const Rig& rig = SyntheticRig();
  for (double lambda : {0.0, 1e-2}) {
    SolverOptions options;
    options.regularization = lambda;
    BlendshapeSolver solver = *BlendshapeSolver::Create(rig, options);
    SolverSummary summary = solver.MakeSummary();
    const FeatureVector target(80.0, 1.5, 2.0);
    solver.Solve(target, &summary);
    CHECK_FALSE(summary.reachable);
    CHECK(summary.termination != SolverTermination::kConverged);
    CHECK(summary.residual > 1.0);
    CHECK(summary.starts == options.max_starts);
    CHECK_FALSE(summary.message.empty());
    // No vertex of the box (nor random points) is closer.
    const auto n = static_cast<int>(rig.blendshapes.size());
    for (int mask = 0; mask < (1 << n); ++mask) {
      Eigen::VectorXd w(n);
      for (int b = 0; b < n; ++b) w(b) = (mask >> b) & 1;
      Result<FeatureVector> f = RigFeatures(rig, w);
      if (!f) continue;
      const double cost = 0.5 * (*f - target).cwiseQuotient(kDefaultFeatureScale).squaredNorm();
      CHECK(summary.cost <= cost + 1e-9);
    }
  }
}

// `rig` plus two shapes with no deltas at all, "browDead" and "eyeDead", appended.
Rig WithDeadShapes(Rig rig) {
  for (const char* name : {"browDead", "eyeDead"}) {
    Blendshape b;
    b.name = name;
    b.deltas = Eigen::Matrix3Xd::Zero(3, static_cast<Eigen::Index>(rig.points.size()));
    rig.blendshapes.push_back(b);
  }
  return rig;
}

TEST_CASE("solver: shapes that move no feature point stay at their rest weight", "[solver]") {
  // The synthetic rig plus two shapes with no deltas at the feature points: at λ = 0, with
  // an unreachable target, and with 3 iterations (starts and escapes that used to move
  // them), they come back at w0, and the other weights and the fit are the rig's own.
  const Rig rig = WithDeadShapes(SyntheticRig());
  const auto live = static_cast<Eigen::Index>(SyntheticRig().blendshapes.size());
  struct Case {
    double lambda;
    int max_iterations;
    FeatureVector target;
  };
  for (const Case& cs :
       {Case{0.0, 200, FeatureVector(80.0, 1.5, 2.0)}, Case{0.0, 3, FeatureVector(10.0, 0.5, 0.2)},
        Case{1e-3, 3, FeatureVector(10.0, 0.5, 0.2)},
        Case{1e-3, 200, FeatureVector(80.0, 1.5, 2.0)}}) {
    SolverOptions options;
    options.regularization = cs.lambda;
    options.max_iterations = cs.max_iterations;
    options.rest_weights = {{"eyeDead", 0.3}};
    BlendshapeSolver solver = *BlendshapeSolver::Create(rig, options);
    SolverSummary summary = solver.MakeSummary();
    solver.Solve(cs.target, &summary);
    INFO("lambda " << cs.lambda << " max_iterations " << cs.max_iterations);
    CHECK(summary.weights(live) == 0.0);
    CHECK(summary.weights(live + 1) == 0.3);
    // The fit is the one of the weights of the rig's own shapes.
    const FeatureVector f = FeaturesOf(SyntheticRig(), summary.weights.head(live));
    CHECK((f - summary.achieved).cwiseAbs().maxCoeff() < 1e-9);
  }
}

TEST_CASE("solver: an all-zero shape changes no other weight", "[solver]") {
  // The synthetic rig with and without two shapes that move nothing, appended: the weights
  // of the rig's own shapes and the fit are the same bits, at λ = 0 and > 0, with 3
  // iterations and 200, reachable and not. (The escape phase used to move the dead shapes
  // too, and each such move restarted the fit: more iterations with more dead shapes.) Three
  // starts: the seeded ones draw for every variable, so with shapes appended the third start
  // draws the same for the rig's own and a fourth would not.
  const Rig plain = SyntheticRig();
  const Rig padded = WithDeadShapes(plain);
  const auto live = static_cast<Eigen::Index>(plain.blendshapes.size());
  int unreachable = 0;
  for (const double lambda : {0.0, 1e-3}) {
    for (const int iterations : {3, 200}) {
      for (const FeatureVector& target :
           {FeatureVector(10.0, 0.5, 0.2), FeatureVector(4.0, 0.42, 0.05),
            FeatureVector(80.0, 1.5, 2.0), FeatureVector(-30.0, 0.1, 0.9)}) {
        SolverOptions options;
        options.regularization = lambda;
        options.max_iterations = iterations;
        options.max_starts = 3;
        BlendshapeSolver a = *BlendshapeSolver::Create(plain, options);
        BlendshapeSolver b = *BlendshapeSolver::Create(padded, options);
        SolverSummary sa = a.MakeSummary(), sb = b.MakeSummary();
        a.Solve(target, &sa);
        b.Solve(target, &sb);
        INFO("lambda " << lambda << " max_iterations " << iterations << " target "
                       << target.transpose());
        CHECK(sb.weights.head(live) == sa.weights);
        CHECK(sb.weights.tail(2).isZero(0.0));
        CHECK(sb.residual == sa.residual);
        CHECK(sb.achieved == sa.achieved);
        CHECK(sb.termination == sa.termination);
        unreachable += sa.reachable ? 0 : 1;
      }
    }
  }
  CHECK(unreachable >= 8);  // the escape phase ran
}

TEST_CASE("solver: a corrective that moves no feature point changes nothing", "[solver]") {
  // A corrective of a dead shape and a live one, its deltas zero at every feature point:
  // it adds no term to the features, so the dead shape stays dead (the escape phase does not
  // move it) and every answer is the same bits as without it.
  const Rig plain = WithDeadShapes(SyntheticRig());
  Rig with = plain;
  CorrectiveShape c;
  c.name = "browDead+" + with.blendshapes.front().name;
  c.shape_a = FindBlendshape(with, "browDead");
  c.shape_b = 0;
  c.deltas = Eigen::Matrix3Xd::Zero(3, static_cast<Eigen::Index>(with.points.size()));
  with.correctives.push_back(c);
  for (const int iterations : {3, 10, 200}) {
    for (const FeatureVector& target :
         {FeatureVector(10.0, 0.5, 0.2), FeatureVector(80.0, 1.5, 2.0),
          FeatureVector(-30.0, 0.1, 0.9)}) {
      SolverOptions options;
      options.regularization = 1e-3;
      options.max_iterations = iterations;
      BlendshapeSolver a = *BlendshapeSolver::Create(plain, options);
      BlendshapeSolver b = *BlendshapeSolver::Create(with, options);
      SolverSummary sa = a.MakeSummary(), sb = b.MakeSummary();
      a.Solve(target, &sa);
      b.Solve(target, &sb);
      INFO("max_iterations " << iterations << " target " << target.transpose());
      CHECK(sb.weights == sa.weights);
      CHECK(sb.residual == sa.residual);
      CHECK(sb.weights(c.shape_a) == 0.0);
    }
  }
}

TEST_CASE("solver: golden problems against SciPy least_squares (trf)", "[solver]") {
  const Json golden =
      Json::parse(ReadFile(std::string(SMILED_TEST_DATA_DIR) + "/solver_golden.json"));
  const Rig& rig = SyntheticRig();
  int worse = 0, better = 0;
  for (const Json& config : golden["synthetic"]) {
    for (double lambda : {0.0, 1e-3}) {
      SolverOptions options;
      options.blendshapes = config["blendshapes"].get<std::vector<std::string>>();
      for (const Json& pair : config["symmetric"]) {
        options.symmetric.emplace_back(pair[0].get<std::string>(), pair[1].get<std::string>());
      }
      options.regularization = lambda;
      BlendshapeSolver solver = *BlendshapeSolver::Create(rig, options);
      SolverSummary summary = solver.MakeSummary();
      for (const Json& problem : config["problems"]) {
        const std::vector<double> t = problem["target"].get<std::vector<double>>();
        solver.Solve(FeatureVector(t[0], t[1], t[2]), &summary);
        const double scipy = problem["scipy_cost"].get<double>();
        INFO(config["name"].get<std::string>()
             << " lambda " << lambda << " target " << t[0] << " " << t[1] << " " << t[2]
             << ": ours " << summary.cost << ", scipy " << scipy);
        CHECK(summary.cost <= scipy + 1e-9);
        if (summary.cost > scipy + 1e-12 && scipy > 1e-12) ++worse;  // closest-point problems
        if (summary.cost < scipy - 1e-9) ++better;
        if (problem["reachable_by_construction"].get<bool>()) CHECK(summary.reachable);
      }
    }
  }
  WARN("vs SciPy: " << better << " problems better by > 1e-9, " << worse << " worse by > 1e-12");
}

TEST_CASE("solver: deterministic", "[solver]") {
  const Rig& rig = SyntheticRig();
  SolverOptions options;
  options.regularization = 1e-3;
  BlendshapeSolver a = *BlendshapeSolver::Create(rig, options);
  BlendshapeSolver b = a;
  SolverSummary sa = a.MakeSummary(), sb = b.MakeSummary();
  const FeatureVector far(70.0, 1.2, 1.0), near(3.0, 0.4, 0.2);
  a.Solve(far, &sa);
  a.Solve(near, &sa);  // history must not matter
  b.Solve(near, &sb);
  CHECK(sa.weights == sb.weights);
  CHECK(sa.iterations == sb.iterations);
}

TEST_CASE("solver: Solve() does not allocate", "[solver]") {
  const Rig& rig = SyntheticRig();
  SolverOptions options;
  options.regularization = 1e-3;
  options.symmetric = {{"mouthSmileLeft", "mouthSmileRight"}};
  BlendshapeSolver solver = *BlendshapeSolver::Create(rig, options);
  SolverSummary summary = solver.MakeSummary();
  const std::vector<FeatureVector> targets = {
      FeatureVector(3.0, 0.4, 0.2), FeatureVector(70.0, 1.2, 1.0), FeatureVector(-5.0, 0.3, 0.0),
      FeatureVector(std::nan(""), 0.3, 0.0)};
#ifdef SMILED_COUNT_ALLOCATIONS
  const long before = g_allocations.load();
#endif
  Eigen::internal::set_is_malloc_allowed(false);
  for (const FeatureVector& t : targets) solver.Solve(t, &summary);
  Eigen::internal::set_is_malloc_allowed(true);
#ifdef SMILED_COUNT_ALLOCATIONS
  CHECK(g_allocations.load() == before);
#endif
  CHECK(summary.termination == SolverTermination::kInvalidTarget);
  // The guard is live: an allocation with it off would assert. (Sanity: it is on now.)
  CHECK(Eigen::internal::is_malloc_allowed());
}

TEST_CASE("solver: options and names are validated", "[solver]") {
  const Rig& rig = SyntheticRig();
  const auto error = [&](const SolverOptions& o) {
    Result<BlendshapeSolver> s = BlendshapeSolver::Create(rig, o);
    REQUIRE_FALSE(s.has_value());
    return s.error();
  };
  SolverOptions o;
  o.blendshapes = {"jawOpen", "nope"};
  CHECK(error(o).code() == StatusCode::kNotFound);
  CHECK(error(o).field() == "options.blendshapes[1]");
  o = {};
  o.blendshapes = {"jawOpen", "jawOpen"};
  CHECK(error(o).code() == StatusCode::kInvalidArgument);
  o = {};
  o.symmetric = {{"mouthSmileLeft", "nope"}};
  CHECK(error(o).code() == StatusCode::kNotFound);
  o = {};
  o.blendshapes = {"mouthSmileLeft"};
  o.symmetric = {{"mouthSmileLeft", "mouthSmileRight"}};
  CHECK(error(o).field() == "options.symmetric[0]");
  o = {};
  o.symmetric = {{"mouthSmileLeft", "mouthSmileRight"}, {"mouthSmileRight", "jawOpen"}};
  CHECK(error(o).code() == StatusCode::kInvalidArgument);
  o = {};
  o.regularization = -1;
  CHECK(error(o).field() == "options.regularization");
  o = {};
  o.feature_scale = Eigen::Vector3d(1, 0, 1);
  CHECK(error(o).field() == "options.feature_scale.lip_corner_extension");
  o = {};
  o.feature_weights = Eigen::Vector3d::Zero();
  CHECK(error(o).code() == StatusCode::kInvalidArgument);
  o = {};
  o.max_iterations = 0;
  CHECK(error(o).field() == "options.max_iterations");
  o = {};
  o.bounds = {{"jawOpen", 0.8, 0.2}};
  CHECK(error(o).code() == StatusCode::kInvalidArgument);
  o = {};
  o.bounds = {{"mouthSmileLeft", 0.0, 0.1}, {"mouthSmileRight", 0.5, 1.0}};
  o.symmetric = {{"mouthSmileLeft", "mouthSmileRight"}};
  CHECK(error(o).field() == "options.bounds");
  o = {};
  o.rest_weights = {{"nope", 0.5}};
  CHECK(error(o).code() == StatusCode::kNotFound);

  const std::vector<FeatureVector> targets = {
      FeatureVector(1, 0.4, 0.1), FeatureVector(1, std::numeric_limits<double>::infinity(), 0)};
  Result<std::vector<NamedSolution>> bad = SolveBlendshapes(rig, targets);
  REQUIRE_FALSE(bad.has_value());
  CHECK(bad.error().field() == "targets[1]");
  Result<std::vector<NamedSolution>> good = SolveBlendshapes(rig, std::span(targets).first(1));
  REQUIRE(good.has_value());
  CHECK(good->at(0).weights.size() == rig.blendshapes.size());
  CHECK(good->at(0).termination == "converged");
}

TEST_CASE("solver: degenerate rigs report degenerate_geometry", "[solver]") {
  Rig rig = SyntheticRig();
  const int pl = FindControlPoint(rig, kPupilLeft), pr = FindControlPoint(rig, kPupilRight);
  rig.neutral.col(pl) = rig.neutral.col(pr);
  for (Blendshape& b : rig.blendshapes) b.deltas.col(pl) = b.deltas.col(pr);  // IPD = 0 everywhere
  BlendshapeSolver solver = *BlendshapeSolver::Create(rig, {});
  SolverSummary summary = solver.MakeSummary();
  solver.Solve(FeatureVector(1, 0.4, 0.1), &summary);
  CHECK(summary.termination == SolverTermination::kDegenerateGeometry);
  CHECK_FALSE(summary.reachable);
}

}  // namespace
}  // namespace smiled

namespace smiled {
namespace {

// ---- issue 20: both corners, per-side targets, rest costs and coupling ------------------

SolverOptions BothCorners() {
  SolverOptions o;
  o.both_corners = true;
  o.regularization = 1e-3;
  o.coupled = {{"mouthSmileLeft", "mouthSmileRight"}};
  o.coupling = 4.0;
  o.rest_costs = {{"mouthSmileLeft", 0.25}, {"jawOpen", 2.0}};
  return o;
}

TEST_CASE("solver: five-residual Jacobian equals central finite differences (issue 20)",
          "[solver]") {
  const Rig& rig = SyntheticRig();
  Result<BlendshapeSolver> solver = BlendshapeSolver::Create(rig, BothCorners());
  REQUIRE(solver.has_value());
  REQUIRE(solver->both_corners());
  const int k = solver->num_variables();
  Rng rng = MakeRng(21);
  const FeatureVector target(4.0, 0.42, 0.1);
  const SideTargets sides{CornerTarget{5.0, 0.43}, CornerTarget{3.0, 0.41}};
  for (int trial = 0; trial < 30; ++trial) {
    Eigen::VectorXd z(k);
    for (int j = 0; j < k; ++j) z(j) = Uniform01(rng);
    Eigen::VectorXd r;
    Eigen::MatrixXd jac;
    REQUIRE(solver->EvaluateResiduals(z, target, &r, &jac, sides));
    REQUIRE(r.size() == 5);
    REQUIRE(jac.rows() == 5);
    Eigen::MatrixXd numeric(5, k);
    const double h = 1e-6;
    for (int j = 0; j < k; ++j) {
      Eigen::VectorXd zp = z, zm = z, rp, rm;
      zp(j) += h;
      zm(j) -= h;
      REQUIRE(solver->EvaluateResiduals(zp, target, &rp, nullptr, sides));
      REQUIRE(solver->EvaluateResiduals(zm, target, &rm, nullptr, sides));
      numeric.col(j) = (rp - rm) / (2 * h);
    }
    INFO("analytic\n" << jac << "\nnumeric\n" << numeric);
    CHECK((jac - numeric).cwiseAbs().maxCoeff() < 1e-6 * (1.0 + numeric.cwiseAbs().maxCoeff()));
  }
}

TEST_CASE("solver: both corners meet one target, or per-side targets (issue 20)", "[solver]") {
  const Rig& rig = SyntheticRig();
  BlendshapeSolver solver = *BlendshapeSolver::Create(rig, BothCorners());
  SolverSummary s = solver.MakeSummary();
  // Weights that make the corners differ give per-side targets that are reachable.
  Eigen::VectorXd w = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(rig.blendshapes.size()));
  w(FindBlendshape(rig, "mouthSmileLeft")) = 0.7;
  w(FindBlendshape(rig, "mouthSmileRight")) = 0.3;
  w(FindBlendshape(rig, "jawOpen")) = 0.2;
  const FeatureVector left = FeaturesOf(rig, w);
  const FeatureVector right = *RigRightFeatures(rig, w);
  const SideTargets sides{CornerTarget{left(0), left(1)}, CornerTarget{right(0), right(1)}};
  solver.Solve(left, sides, &s);
  CHECK(s.reachable);
  CHECK(s.both_corners);
  CHECK(s.achieved(0) == Approx(left(0)).margin(1e-6));
  CHECK(s.achieved_right(0) == Approx(right(0)).margin(1e-6));
  CHECK(s.achieved_right(1) == Approx(right(1)).margin(1e-8));
  // One target: both corners at it.
  const FeatureVector sym(4.0, 0.40, 0.08);
  solver.Solve(sym, &s);
  REQUIRE(s.reachable);
  CHECK((*RigRightFeatures(rig, s.weights)).head<2>().isApprox(sym.head<2>(), 1e-6));
  CHECK(FeaturesOf(rig, s.weights).isApprox(sym, 1e-6));
  // Without both_corners the right corner is reported, not fitted.
  SolverOptions left_only = BothCorners();
  left_only.both_corners = false;
  BlendshapeSolver plain = *BlendshapeSolver::Create(rig, left_only);
  CHECK_FALSE(plain.both_corners());
  SolverSummary p = plain.MakeSummary();
  plain.Solve(sym, &p);
  CHECK(p.reachable);
  CHECK_FALSE(p.both_corners);
  CHECK(std::isfinite(p.achieved_right(0)));
}

TEST_CASE("solver: a rig without a right corner fits the left one (issue 20)", "[solver]") {
  Rig rig = SyntheticRig();
  const int right = FindControlPoint(rig, kMouthCornerRight);
  REQUIRE(right >= 0);
  const int last = static_cast<int>(rig.points.size()) - 1;
  std::swap(rig.points[static_cast<std::size_t>(right)], rig.points.back());
  rig.neutral.col(right).swap(rig.neutral.col(last));
  rig.points.pop_back();
  rig.neutral.conservativeResize(3, last);
  for (Blendshape& b : rig.blendshapes) {
    b.deltas.col(right).swap(b.deltas.col(last));
    b.deltas.conservativeResize(3, last);
  }
  for (CorrectiveShape& c : rig.correctives) {
    c.deltas.col(right).swap(c.deltas.col(last));
    c.deltas.conservativeResize(3, last);
  }
  INFO(ValidateRig(rig).ToString());
  REQUIRE(ValidateRig(rig).ok());
  BlendshapeSolver solver = *BlendshapeSolver::Create(rig, BothCorners());
  CHECK(solver.num_residuals() == 3);
  SolverSummary s = solver.MakeSummary();
  solver.Solve(FeatureVector(4.0, 0.40, 0.08), &s);
  CHECK(s.reachable);
  CHECK_FALSE(s.both_corners);
  CHECK(std::isnan(s.achieved_right(0)));
}

TEST_CASE("solver: rest costs and coupling choose among exact solutions (issue 20)", "[solver]") {
  const Rig& rig = SyntheticRig();
  SolverOptions cheap = BothCorners();
  cheap.coupled.clear();
  cheap.coupling = 0.0;
  cheap.rest_costs = {{"mouthSmileLeft", 0.05}, {"mouthSmileRight", 0.05}};
  SolverOptions dear = cheap;
  dear.rest_costs = {{"mouthSmileLeft", 20.0}, {"mouthSmileRight", 20.0}};
  BlendshapeSolver a = *BlendshapeSolver::Create(rig, cheap);
  BlendshapeSolver b = *BlendshapeSolver::Create(rig, dear);
  SolverSummary sa = a.MakeSummary(), sb = b.MakeSummary();
  const FeatureVector t(5.0, 0.41, 0.06);
  a.Solve(t, &sa);
  b.Solve(t, &sb);
  REQUIRE(sa.reachable);
  REQUIRE(sb.reachable);
  const int smile = FindBlendshape(rig, "mouthSmileLeft");
  CHECK(sa.weights(smile) > sb.weights(smile) + 1e-3);  // cheap smile: used more
  // Validation.
  SolverOptions bad = BothCorners();
  bad.coupling = -1.0;
  CHECK(BlendshapeSolver::Create(rig, bad).error().field() == "options.coupling");
  bad = BothCorners();
  bad.rest_costs = {{"jawOpen", 0.0}};
  CHECK(BlendshapeSolver::Create(rig, bad).error().field() == "options.rest_costs.jawOpen");
  bad = BothCorners();
  bad.coupled = {{"mouthSmileLeft", "nope"}};
  CHECK(BlendshapeSolver::Create(rig, bad).error().code() == StatusCode::kNotFound);
  bad = BothCorners();
  bad.symmetric = {{"mouthSmileLeft", "mouthSmileRight"}};
  CHECK(BlendshapeSolver::Create(rig, bad).error().field() == "options.coupled[0]");
}

TEST_CASE("solver: the exact rest step with coupled pairs (issue 17)", "[solver]") {
  // BothCorners' rest cost (rest costs, the smile pair coupled, five residuals) with the
  // exact coupled step against the add-only active set (rest_release = false), and against
  // brute force: no feasible descent of the linearised rest problem at the answer.
  const Rig& rig = SyntheticRig();
  const auto n = static_cast<Eigen::Index>(rig.blendshapes.size());
  Rng rng = MakeRng(23);
  test::RestTally tally;
  double max_gap = 0.0;
  for (int trial = 0; trial < 40; ++trial) {
    SolverOptions options = BothCorners();
    const Eigen::VectorXd w0 = trial % 2 == 1
                                   ? RandomRestPose(rig, 0.4, &rng, &options)
                                   : Eigen::VectorXd(Eigen::VectorXd::Zero(n));  // half in the box
    // Q = (w − w0)ᵀ D (w − w0) + wᵀ L w.
    Eigen::MatrixXd d = Eigen::MatrixXd::Identity(n, n), l = Eigen::MatrixXd::Zero(n, n);
    for (const auto& [name, cost] : options.rest_costs) {
      const int b = FindBlendshape(rig, name);
      d(b, b) = cost;
    }
    for (const auto& [name_a, name_b] : options.coupled) {
      const int a = FindBlendshape(rig, name_a), b = FindBlendshape(rig, name_b);
      l(a, a) += options.coupling;
      l(b, b) += options.coupling;
      l(a, b) -= options.coupling;
      l(b, a) -= options.coupling;
    }
    const auto q = [&](const Eigen::VectorXd& w) {
      return (w - w0).dot(d * (w - w0)) + w.dot(l * w);
    };
    test::RestWalks walks(rig, options);
    const SolverSummary &a = walks.a, &b = walks.b;
    BlendshapeSolver& solver = walks.solver;
    REQUIRE(solver.num_variables() == n);  // variables = shapes (no ties)
    Eigen::VectorXd w(n);
    for (Eigen::Index j = 0; j < n; ++j) w(j) = Uniform01(rng) < 0.5 ? Uniform01(rng) : 0.0;
    const FeatureVector target = FeaturesOf(rig, w);
    if (!walks.Solve(target, "coupled trial " + std::to_string(trial))) continue;
    INFO("coupled trial " << trial);
    const double qa = q(a.weights), qb = q(b.weights);
    CHECK(qa <= qb + 1e-9 * (1.0 + qb));  // issue 17: within 1e-9
    tally.Add(qa, qb);
    Eigen::VectorXd r;
    Eigen::MatrixXd jac;
    REQUIRE(solver.EvaluateResiduals(a.weights, target, &r, &jac));
    const double qmin = LinearisedRestMinimum(jac, d, l, a.weights, w0, solver.lower_bounds(),
                                              solver.upper_bounds());
    CHECK(qmin >= qa - 1e-9 * (1.0 + qa));
    max_gap = std::max(max_gap, (qa - qmin) / (1.0 + qa));
  }
  CHECK(tally.compared > 10);
  WARN("coupled: dQ / (1 + Q) against the add-only active set over "
       << tally.compared << " exact targets: up to " << tally.max_rise << " higher ("
       << tally.higher << " by > 1e-9), " << tally.max_fall << " lower (" << tally.lower
       << "); max linearised gap " << max_gap);
}

TEST_CASE("solver: the five-residual solve does not allocate (issue 20)", "[solver]") {
  const Rig& rig = SyntheticRig();
  BlendshapeSolver solver = *BlendshapeSolver::Create(rig, BothCorners());
  SolverSummary summary = solver.MakeSummary();
  const SideTargets sides{CornerTarget{6.0, 0.42}, std::nullopt};
#ifdef SMILED_COUNT_ALLOCATIONS
  const long before = g_allocations.load();
#endif
  Eigen::internal::set_is_malloc_allowed(false);
  for (const FeatureVector& t : {FeatureVector(3.0, 0.4, 0.2), FeatureVector(70.0, 1.2, 1.0),
                                 FeatureVector(-5.0, 0.3, 0.0)}) {
    solver.Solve(t, &summary);
    solver.Solve(t, sides, &summary);
  }
  Eigen::internal::set_is_malloc_allowed(true);
#ifdef SMILED_COUNT_ALLOCATIONS
  CHECK(g_allocations.load() == before);
#endif
  CHECK(summary.both_corners);
}

TEST_CASE("solver: the default smile solve does not allocate (issue 20)", "[solver]") {
  const Rig& rig = SyntheticRig();
  SmileSolver solver = *SmileSolver::Create(rig);
  SolverSummary summary = solver.MakeSummary();
#ifdef SMILED_COUNT_ALLOCATIONS
  const long before = g_allocations.load();
#endif
  Eigen::internal::set_is_malloc_allowed(false);
  for (const FeatureVector& t : {FeatureVector(3.0, 0.4, 0.2), FeatureVector(70.0, 1.2, 1.0),
                                 FeatureVector(-7.0, 0.35, 0.0)}) {
    solver.Solve(t, &summary);
  }
  Eigen::internal::set_is_malloc_allowed(true);
#ifdef SMILED_COUNT_ALLOCATIONS
  CHECK(g_allocations.load() == before);
#endif
  CHECK_FALSE(summary.reachable);  // the last two are out of reach: every stage was tried
}

}  // namespace
}  // namespace smiled
