// server/api/rig_solve.h — the solving half of the rig routes: a request's options checked
// against a rig and turned into core's SolverOptions, the default smile shapes, and the
// deterministic solve of many targets (fixed solver seed, nothing shared between
// requests), serialised in the contract's shape (proto/openapi.json RigSolution).
//
// Thread-safety: free functions on values; safe from any thread.
#ifndef SMILED_SERVER_API_RIG_SOLVE_H_
#define SMILED_SERVER_API_RIG_SOLVE_H_

#include <cstddef>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "server/api/api.h"
#include "server/api/rig_request.h"
#include "server/model/model.h"
#include "server/rigs/rig_cache.h"
#include "smiled/rig.h"
#include "smiled/smile_defaults.h"
#include "smiled/solver.h"

namespace smiled::server::rig_api {

// The default S of DESIGN §5: the model's scaled space (divisor per feature), else the
// ranges of the default sweep (no model, or a model without a 3-feature scaling).
Eigen::Vector3d FeatureScale(const Model* model);

// Checks the names of `in` against `rig` (unknown, listed twice, outside the subset, in
// two pairs: each an error naming the request's field) and builds core's options.
SolverOptions ResolveOptions(const SolveOptionsInput& in, const Rig& rig,
                             const Eigen::Vector3d& scale, Errors* errors);

// The default solve set of GET /v1/rigs/{id}/smiles (see rig_solve.cpp).
std::vector<NamedField> DefaultSmileShapes(const Rig& rig);

// One solved target in the contract's shape (weights over every blendshape of the rig).
struct SolvedPoint {
  Eigen::VectorXd weights;  // one per blendshape of the rig, in the rig's order
  FeatureVector achieved;
  FeatureVector achieved_right;  // NaN when the rig has no right corner (then not sent)
  std::shared_ptr<const std::vector<std::string>> shapes;  // the shapes the solve could move
  std::string_view shape_set;  // the default solve's stage ("smile" …); empty for options
  double residual = 0.0;
  bool reachable = false;
  int iterations = 0;
  std::string_view termination;
};

// Per-side targets (ParseTargets) the solve can honour: a `right` override needs a rig with
// mouth_corner_right and a solve that fits both corners (the default smile solve;
// `options_given` explicit options fit the left corner only, SolverOptions::both_corners
// unset). Each one that cannot is an error naming targets[i].right.
void CheckSideTargets(const Rig& rig, bool options_given, std::span<const SideTargets> sides,
                      Errors* errors);

// Solves every target with one solver: 422 for options core refuses, else the problem of
// the core error. `sides`: empty, or one per target (SideTargets overrides).
Parsed<std::vector<SolvedPoint>> SolveAll(const Rig& rig, const SolverOptions& options,
                                          std::span<const FeatureVector> targets,
                                          std::span<const SideTargets> sides = {});
// The default smile solve (no `options` in the request; smiled/smile_defaults.h): both
// corners, the smile's own shapes first, Left/Right pairs tied, the least weighted
// activation. Each point names its stage (shape_set) and that stage's shapes.
Parsed<std::vector<SolvedPoint>> SolveDefaultSmiles(const Rig& rig, const Eigen::Vector3d& scale,
                                                    std::span<const FeatureVector> targets,
                                                    std::span<const SideTargets> sides = {});
// The same on a registered rig, with a solver from its pool (server/rigs/solver_pool.h):
// the same answers, without building the solver again on every request.
Parsed<std::vector<SolvedPoint>> SolveDefaultSmiles(const RegisteredRig& rig,
                                                    const Eigen::Vector3d& scale,
                                                    std::span<const FeatureVector> targets,
                                                    std::span<const SideTargets> sides = {});
// What GET /v1/rigs/{id}/smiles adds to a solution: the sampled point, and its scores when
// the model has them (DESIGN §11).
struct SampleMembers {
  FeatureVector point;
  bool scored = false;  // then "confidence" and "quality" are written
  double confidence = 0.0;
  double quality_mean = 0.0;
  double quality_sd = 0.0;
};

// Writes the contract's RigSolution of solved points as JSON text: the bytes nlohmann::json
// gives when dumping (JsonText) the document of the solution, without building it
// (issue 17, "A cheaper runtime call": building and dumping 52 named weights per point was
// a fifth of the rig call). Members come in the order nlohmann::json writes an object (its
// std::map, by key bytes); the weights object's keys are laid out once per writer, each
// quoted as dump() quotes it; numbers are written by nlohmann::json's own float writer
// (NaN and infinities as null, as dump() does). Each stage's shape list is written once.
//
// Thread-safety: one writer per request (it memoises the shape lists it has written).
class SolutionWriter {
 public:
  explicit SolutionWriter(const Rig& rig);
  // Appends the solution `p` (solved on the writer's rig) to `out`, with the members of
  // `sample` when given.
  void Append(const SolvedPoint& p, const SampleMembers* sample, std::string* out);

 private:
  const std::string& ShapesJson(const std::shared_ptr<const std::vector<std::string>>& shapes);

  std::vector<std::pair<std::string, Eigen::Index>> keys_;   // `"name":`, blendshape index
  std::vector<std::pair<const void*, std::string>> shapes_;  // a shape list, its JSON
};

// The JSON text of the object `members` with one more member, `key` (a name none of
// `members` has) whose value is the JSON text `raw`, in the place nlohmann::json's key order
// gives it: the bytes of JsonText of the object holding that member.
std::string JsonObjectWith(const nlohmann::json& members, std::string_view key,
                           std::string_view raw);

// POST /v1/rigs/{id}/solve, POST /v1/solve and GET /v1/rigs/{id}/smiles (solve_routes.cpp);
// `upload_bytes` bounds the inline-rig body.
void RegisterSolveRoutes(HttpServer& server, const ApiContext& context, std::size_t upload_bytes);

}  // namespace smiled::server::rig_api

#endif  // SMILED_SERVER_API_RIG_SOLVE_H_
