// The rest phase of the all-52 regularised solve on the facecap rig (facecap_fixture.h;
// issue 17, the case of BM_SolveAll52Regularised): the exact linearised steps
// (SolverOptions::rest_release, solver_rest.cpp) against the add-only active set they
// replace, on random reachable targets and on the demo smiles. The brute-force oracle of
// the linearised problem is in solver_test.cpp (small rig: 3^k assignments).
#include <algorithm>
#include <cmath>
#include <vector>

#include <catch2/catch.hpp>

#include "facecap_fixture.h"
#include "smiled/random.h"
#include "smiled/rig.h"
#include "smiled/solver.h"

namespace smiled {
namespace {

using test::DemoLevelPoints;
using test::JsonRig;

TEST_CASE("solver_rest_facecap: exact rest steps keep the add-only answer (issue 17)",
          "[solver][facecap]") {
  const Rig& rig = JsonRig();
  const auto n = static_cast<Eigen::Index>(rig.blendshapes.size());
  SolverOptions options;
  options.regularization = 1e-3;
  SolverOptions old = options;
  old.rest_release = false;
  BlendshapeSolver solver = *BlendshapeSolver::Create(rig, options);
  BlendshapeSolver reference = *BlendshapeSolver::Create(rig, old);
  // Targets as the benchmark draws them (every shape uniform in [0, 0.5]), then the demo's.
  std::vector<FeatureVector> targets;
  Rng rng = MakeRng(42);
  while (targets.size() < 300) {
    Eigen::VectorXd w(n);
    for (Eigen::Index b = 0; b < n; ++b) w(b) = 0.5 * Uniform01(rng);
    if (Result<FeatureVector> f = RigFeatures(rig, w)) targets.push_back(*f);
  }
  for (const auto& [level, points] : DemoLevelPoints()) {
    targets.insert(targets.end(), points.begin(), points.end());
  }
  SolverSummary a = solver.MakeSummary(), b = reference.MakeSummary();
  double max_rise = 0.0, max_fall = 0.0;
  int lower_q = 0, converged = 0;
  for (std::size_t i = 0; i < targets.size(); ++i) {
    solver.Solve(targets[i], &a);
    reference.Solve(targets[i], &b);
    INFO("target " << i << " " << a.message);
    CHECK(a.reachable == b.reachable);
    if (b.termination == SolverTermination::kConverged) {
      ++converged;
      CHECK(a.termination == SolverTermination::kConverged);
      CHECK(a.max_scaled_error <= options.exact_tolerance);
    }
    CHECK(a.weights.minCoeff() >= 0.0);
    CHECK(a.weights.maxCoeff() <= 1.0);
    CHECK((RigFeatures(rig, a.weights).value() - a.achieved).cwiseAbs().maxCoeff() < 1e-12);
    // Q = ‖w‖² here (w0 = 0, unit costs, no ties).
    const double qa = a.weights.squaredNorm(), qb = b.weights.squaredNorm();
    CHECK(qa <= qb + 1e-9 * (1.0 + qb));
    max_rise = std::max(max_rise, (qa - qb) / (1.0 + qb));
    max_fall = std::max(max_fall, (qb - qa) / (1.0 + qb));
    lower_q += qa < qb - 1e-9 * (1.0 + qb) ? 1 : 0;
  }
  CHECK(converged > 0);
  WARN("dQ / (1 + Q) against the add-only active set over "
       << targets.size() << " targets: up to " << max_rise << " higher, " << max_fall << " lower ("
       << lower_q << " lower by > 1e-9)");
}

}  // namespace
}  // namespace smiled
