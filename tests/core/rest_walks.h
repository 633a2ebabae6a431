// tests/core/rest_walks.h — the two rest phases of the blendshape solve side by side (issue
// 17): the exact linearised steps (SolverOptions::rest_release, the default) and the add-only
// active set they replace (rest_release = false), on the same options, with the checks that
// must hold whichever stationary point of Q each ends at. Used by solver_test.cpp and
// solver_rest_facecap_test.cpp; each compares Q with its own oracle of the rest cost.
#ifndef SMILED_TESTS_CORE_REST_WALKS_H_
#define SMILED_TESTS_CORE_REST_WALKS_H_

#include <algorithm>
#include <string>

#include <catch2/catch.hpp>

#include "smiled/rig.h"
#include "smiled/solver.h"

namespace smiled::test {

struct RestWalks {
  RestWalks(const Rig& rig, const SolverOptions& options)
      : exact_tolerance(options.exact_tolerance),
        solver(*BlendshapeSolver::Create(rig, options)),
        reference(*BlendshapeSolver::Create(rig, WithoutRelease(options))),
        a(solver.MakeSummary()),
        b(reference.MakeSummary()) {}

  // Solves `target` both ways into a (exact steps) and b (add-only): the same reach and
  // weights in the box; true when the add-only walk ended exact, and then the exact steps
  // did too, to exact_tolerance.
  bool Solve(const FeatureVector& target, const std::string& label) {
    solver.Solve(target, &a);
    reference.Solve(target, &b);
    INFO(label << " " << a.message << ", iterations " << a.iterations << " vs " << b.iterations);
    CHECK(a.reachable == b.reachable);
    CHECK(a.weights.minCoeff() >= 0.0);
    CHECK(a.weights.maxCoeff() <= 1.0);
    if (b.termination != SolverTermination::kConverged) return false;
    CHECK(a.termination == SolverTermination::kConverged);
    CHECK(a.max_scaled_error <= exact_tolerance);
    return true;
  }

  static SolverOptions WithoutRelease(SolverOptions o) {
    o.rest_release = false;
    return o;
  }

  double exact_tolerance;
  BlendshapeSolver solver;
  BlendshapeSolver reference;
  SolverSummary a, b;
};

// Q of the exact steps (qa) against the add-only walk's (qb), relative to 1 + qb.
struct RestTally {
  void Add(double qa, double qb) {
    const double scale = 1.0 + qb;
    max_rise = std::max(max_rise, (qa - qb) / scale);
    max_fall = std::max(max_fall, (qb - qa) / scale);
    lower += qa < qb - 1e-9 * scale ? 1 : 0;
    higher += qa > qb + 1e-9 * scale ? 1 : 0;
    ++compared;
  }
  double max_rise = 0.0, max_fall = 0.0;
  int lower = 0, higher = 0;  // by more than 1e-9
  int compared = 0;
};

}  // namespace smiled::test

#endif  // SMILED_TESTS_CORE_REST_WALKS_H_
