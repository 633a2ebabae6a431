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

struct Generated {
  std::shared_ptr<const Model> model;
  SmilesResult result;
};
// Parses level, count, seed, m, r, n, t, model_version and samples. An empty positive
// region is a 422 "empty-region" problem carrying the parameters. Without a `seed`
// parameter the seed comes from `context.seeds` (a 500 when it is empty).
Parsed<Generated> GenerateSmiles(const HttpRequest& request, const ApiContext& context);

// {"m","r","n","t","r_rule","m_rule"} of the parameters used.
nlohmann::json ParamsJson(const PvlParams& params, bool m_auto = false);

}  // namespace smiled::server

#endif  // SMILED_SERVER_API_GENERATION_H_
