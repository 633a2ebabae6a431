// server/api/generation.h — the parameter handling shared by GET /v1/smiles and
// GET /v1/rigs/{id}/smiles: which model version, which level, PVL overrides, count and
// seed, and the sampling itself with its errors mapped to problem+json.
#ifndef SMILED_SERVER_API_GENERATION_H_
#define SMILED_SERVER_API_GENERATION_H_

#include <array>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "server/api/api.h"
#include "server/api/api_util.h"
#include "server/model/model.h"
#include "server/trainer/trainer.h"
#include "smiled/character.h"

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

// What character= produced (DESIGN §13, smiled/character.h): the base of the character at
// this level and model version, and how its smiles were drawn around it.
struct CharacterSmiles {
  std::string id;
  double style_radius = kDefaultStyleRadius;
  std::array<double, 3> anchor{};  // raw units: the version-independent anchor
  std::array<double, 3> base{};    // raw units: the base of this version
  bool projected = false;          // the region lacks the anchor: base = the nearest point found
  double distance = 0.0;           // |base - anchor| in scaled space
  std::size_t proposals = 0;       // of the jitter
  bool fell_back = false;          // the jitter hit its cap: some points are the base
  std::string note;                // why, when fell_back
};

struct Generated {
  std::shared_ptr<const Model> model;
  SmilesResult result;
  AutoMBy m_auto_by = AutoMBy::kHoldout;  // what m = auto used (when result.m_auto)
  bool spread = false;        // spread=true: result.points is a spread set (DESIGN §13)
  double min_distance = 0.0;  // spread: its smallest pairwise distance in scaled space
  std::optional<CharacterSmiles> character = std::nullopt;  // character=ID was given
};

// The query parameters of a character (DESIGN §13). character: 1 to kMaxCharacterIdBytes
// bytes of UTF-8 without control characters; style_radius: a number in (0,
// kMaxStyleRadius], default kDefaultStyleRadius, only with character. 422 naming
// query.character / query.style_radius otherwise. nullopt without character=.
struct CharacterQuery {
  std::string id;
  double style_radius = kDefaultStyleRadius;
};
Parsed<std::optional<CharacterQuery>> CharacterFor(const HttpRequest& request);

// The membership test, in scaled space, of the region a generation call samples: the
// model's domain box, PVL (region = pvl) and confidence >= c (c > 0 or region =
// perception). `calibration` is the one the sampler used (SmilesResult::calibration, where
// a model without perception model has c = 0). The test uses Model::Predict and
// Model::Perceive at the raw point Scaling::Inverse(x), the point the answer reports.
RegionTest RegionTestOf(std::shared_ptr<const Model> model, int level,
                        const PvlOverrides& overrides, const Calibration& calibration);

// The base of character `id` at `level` of `model` for that region (smiled/character.h):
// the anchor when the region contains it, else the nearest point found from the model's
// kCharacterPoolSize-point pool (seed kCharacterPoolSeed). Errors: Sample's.
Result<CharacterBase> CharacterBaseOf(const std::shared_ptr<const Model>& model, int level,
                                      std::string_view id, const PvlOverrides& overrides,
                                      const Calibration& calibration);

// {"character": {"id", "base" {features}, "anchor" {features}, "base_rule" ("anchor" |
// "nearest"), "distance", "style_radius", "proposals", "fallback"[, "note"]}} with
// character=, else {}.
nlohmann::json CharacterJson(const Generated& generated);

// Largest `count` of a spread set (its candidate pool is kSpreadPoolFactor × count).
inline constexpr std::int64_t kMaxSpreadCount = 200;
// spread=true picks the `count` points of an exact-uniform pool of kSpreadPoolFactor ×
// count draws (the sampler, same seed) that greedy farthest-point selection in scaled space
// keeps (smiled/spread.h): the answer's points, confidence and quality in selection order.
// Absent or false: the iid draws. 422 naming query.spread for another value, query.count
// above kMaxSpreadCount.
// {"spread": true, "min_distance": d} of a spread set (null for one point), else {}.
nlohmann::json SpreadJson(const Generated& generated);
// Parses level, count, seed, spread, character, style_radius, m, r, n, t, m_auto_by,
// min_confidence, region, model_version and samples. With character= the points are drawn
// uniformly within style_radius of the character's base (scaled space, clipped to the
// region; smiled/character.h), from `seed` on the stream CharacterHash(id, level), and
// acceptance_rate is that draw's; spread=true with character= is a 422 naming query.spread. An
// empty region is a 422 "empty-region" problem carrying the parameters (and for a calibrated region
// the level, c and the best confidence there). Without a `seed` parameter the seed comes from
// `context.seeds` (a 500 when it is empty).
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
