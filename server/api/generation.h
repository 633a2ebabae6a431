// server/api/generation.h — the parameter handling shared by GET /v1/smiles and
// GET /v1/rigs/{id}/smiles: which model version, which level, PVL overrides, count and
// seed, and the sampling itself with its errors mapped to problem+json.
#ifndef SMILED_SERVER_API_GENERATION_H_
#define SMILED_SERVER_API_GENERATION_H_

#include <memory>

#include <nlohmann/json.hpp>

#include "server/api/api.h"
#include "server/api/api_util.h"
#include "server/model/model.h"
#include "server/trainer/trainer.h"

namespace smiled::server {

// Largest `count` of one request.
inline constexpr std::int64_t kMaxCount = 1000;

// The trainer's status on a primary; on a replica (no trainer) "idle" with the served
// version of the registry.
TrainingStatus TrainingStatusOf(const ApiContext& context);

// 503 urn:smiled:problem:no-model with the "training" status and Retry-After.
HttpResponse NoModelProblem(const ApiContext& context);

// `model_version` if given (404 when unknown), else the current model (503 no-model).
Parsed<std::shared_ptr<const Model>> ModelFor(const HttpRequest& request,
                                              const ApiContext& context);
// The required `level` (a label or bin index; 422 listing the valid ones).
Parsed<int> LevelFor(const HttpRequest& request, const Model& model);
// m (number or "auto"), r (number or "auto"), n, t from the query; `with_m` false ignores m.
Parsed<PvlOverrides> OverridesFor(const HttpRequest& request, bool with_m);
// min_confidence (in [0, 1); default the server's --min-confidence) and region (pvl, the
// default, or perception) from the query (DESIGN §11); 422 naming the field otherwise.
Parsed<Calibration> CalibrationFor(const HttpRequest& request, const ApiContext& context);
// m_auto_by (holdout, the default, or estimated) from the query; 422 naming it otherwise.
Parsed<AutoMBy> AutoMByFor(const HttpRequest& request);

struct Generated {
  std::shared_ptr<const Model> model;
  SmilesResult result;
  AutoMBy m_auto_by = AutoMBy::kHoldout;  // what m = auto used (when result.m_auto)
  bool spread = false;        // spread=true: result.points is a spread set (DESIGN §13)
  double min_distance = 0.0;  // spread: its smallest pairwise distance in scaled space
};

// Largest `count` of a spread set (its candidate pool is kSpreadPoolFactor × count).
inline constexpr std::int64_t kMaxSpreadCount = 200;
// spread=true picks the `count` points of an exact-uniform pool of kSpreadPoolFactor ×
// count draws (the sampler, same seed) that greedy farthest-point selection in scaled space
// keeps (smiled/spread.h): the answer's points, confidence and quality in selection order.
// Absent or false: the iid draws. 422 naming query.spread for another value, query.count
// above kMaxSpreadCount.
// {"spread": true, "min_distance": d} of a spread set (null for one point), else {}.
nlohmann::json SpreadJson(const Generated& generated);
// Parses level, count, seed, spread, m, r, n, t, m_auto_by, min_confidence, region, model_version
// and samples. An empty region is a 422 "empty-region" problem carrying the parameters
// (and for a calibrated region the level, c and the best confidence there). Without a
// `seed` parameter the seed comes from `context.seeds` (a 500 when it is empty).
Parsed<Generated> GenerateSmiles(const HttpRequest& request, const ApiContext& context);

// {"m","r","n","t","r_rule","m_rule"[,"m_auto_by"]} of the parameters used; m_rule is
// "auto" (m = auto), "positives" (the default rule, smiled/pvl.h DefaultM) or "fixed".
nlohmann::json ParamsJson(const PvlParams& params, bool m_auto = false,
                          AutoMBy m_auto_by = AutoMBy::kHoldout);

// The calibration members of a generation answer (DESIGN §11): "min_confidence",
// "region", "estimated_precision" {value, se} and "variety" of the region sampled (null
// without a perception model) and "note" when there is one.
nlohmann::json CalibrationJson(const SmilesResult& result);
// One point of a generation answer: its features plus "confidence" and "quality"
// {mean, sd} when the model has a perception model.
nlohmann::json SmilePointJson(const SmilesResult& result, std::size_t i);

}  // namespace smiled::server

#endif  // SMILED_SERVER_API_GENERATION_H_
