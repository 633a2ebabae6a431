#include "server/api/generation.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "server/http/utf8_text.h"
#include "server/model/model_json.h"
#include "server/trainer/trainer_json.h"
#include "smiled/random.h"
#include "smiled/spread.h"

namespace smiled::server {

using nlohmann::json;

TrainingStatus TrainingStatusOf(const ApiContext& c) {
  if (c.trainer) return c.trainer->status();
  TrainingStatus s;
  s.state = "idle";
  s.serving_version = c.models->CurrentVersion();
  s.last_published_at = c.models->last_published_at();
  return s;
}

HttpResponse NoModelProblem(const ApiContext& c) {
  const TrainingStatus status = TrainingStatusOf(c);
  std::string why = "no model has been published yet";
  if (status.last_attempt && !status.last_attempt->reason.empty()) {
    why += ": " + status.last_attempt->reason;
  }
  // A data problem (issue 19) does not pass by itself: 409 naming the faces, no Retry-After.
  if (status.last_attempt && status.last_attempt->outcome == TrainOutcome::kDataProblem) {
    return WithProblemMembers(Problem(409, "No model", why, {}, "urn:smiled:problem:data"),
                              {{"training", TrainingStatusToJson(status)},
                               {"face_ids", status.last_attempt->faces},
                               {"face_count", status.last_attempt->faces_total}});
  }
  HttpResponse r =
      WithProblemMembers(Problem(503, "No model", why, {}, "urn:smiled:problem:no-model"),
                         {{"training", TrainingStatusToJson(status)}});
  r.headers.emplace_back("Retry-After", "5");
  return r;
}

Parsed<std::shared_ptr<const Model>> ModelFor(const HttpRequest& request, const ApiContext& c) {
  auto version = QueryModelVersion(request);
  if (!version) return Fail(ProblemFromStatus(version.error()));
  if (*version) {
    auto model = c.models->Version(**version);
    if (!model) {
      if (model.error().code() == StatusCode::kNotFound) {
        return Fail(Problem(404, "Not Found", fmt::format("no model version {}", **version),
                            {{"query.model_version", "no such version"}}));
      }
      return Fail(ProblemFromStatus(model.error()));
    }
    return *model;
  }
  auto current = c.models->Current();
  if (!current) return Fail(NoModelProblem(c));
  return current;
}

Parsed<int> LevelFor(const HttpRequest& request, const Model& model) {
  auto level = request.Query("level");
  if (!level) return Fail(ValidationProblem("level is required", {{"query.level", "is required"}}));
  auto index = model.ResolveLevel(*level);
  if (!index) {
    return Fail(WithProblemMembers(ProblemFromStatus(index.error().WithFieldPrefix("query")),
                                   {{"levels", model.labels()}}));
  }
  return *index;
}

Parsed<PvlOverrides> OverridesFor(const HttpRequest& request, bool with_m) {
  PvlOverrides o;
  if (with_m) {
    if (auto m = request.Query("m"); m && *m == "auto") {
      o.m_auto = true;
    } else {
      auto mv = QueryInt(request, "m", 1, 1000000);
      if (!mv) {
        return Fail(ValidationProblem(
            "invalid m", {{"query.m", "must be 'auto' or an integer in [1, 1000000]"}}));
      }
      if (*mv) o.m = static_cast<int>(**mv);
    }
  }
  auto n = QueryInt(request, "n", 1, 1000000);
  if (!n) return Fail(ProblemFromStatus(n.error()));
  if (*n) o.n = static_cast<int>(**n);
  auto t = QueryDouble(request, "t", 0.0, 1.0);
  if (!t) return Fail(ProblemFromStatus(t.error()));
  if (*t) o.t = **t;
  if (auto r = request.Query("r"); r && *r == "auto") {
    o.r_auto = true;
  } else {
    auto rv = QueryDouble(request, "r", 0.0, 1e6, /*min_exclusive=*/true);
    if (!rv) {
      return Fail(
          ValidationProblem("invalid r", {{"query.r", "must be 'auto' or a number in (0, 1e6]"}}));
    }
    if (*rv) o.r = **rv;
  }
  return o;
}

Parsed<Calibration> CalibrationFor(const HttpRequest& request, const ApiContext& c) {
  Calibration out;
  out.min_confidence = c.config ? c.config->min_confidence : kDefaultMinConfidence;
  auto mc = QueryDouble(request, "min_confidence", 0.0, 1.0);
  if (!mc || (*mc && !(**mc < 1.0))) {
    return Fail(ValidationProblem("invalid min_confidence",
                                  {{"query.min_confidence", "must be a number in [0, 1)"}}));
  }
  if (*mc) out.min_confidence = **mc;
  if (auto region = request.Query("region")) {
    auto kind = RegionKindFromName(*region);
    if (!kind) {
      return Fail(
          ValidationProblem("invalid region", {{"query.region", "must be 'pvl' or 'perception'"}}));
    }
    out.region = *kind;
  }
  return out;
}

Parsed<AutoMBy> AutoMByFor(const HttpRequest& request) {
  auto by = request.Query("m_auto_by");
  if (!by) return AutoMBy::kHoldout;
  auto parsed = AutoMByFromName(*by);
  if (!parsed) {
    return Fail(ValidationProblem("invalid m_auto_by",
                                  {{"query.m_auto_by", "must be 'holdout' or 'estimated'"}}));
  }
  return *parsed;
}

json ParamsJson(const PvlParams& p, bool m_auto, AutoMBy m_auto_by) {
  json out = {{"m", p.m},
              {"r", p.r},
              {"n", p.n},
              {"t", p.t},
              {"r_rule", p.r_auto ? "auto" : "fixed"},
              {"m_rule", m_auto ? "auto" : (p.m_default ? "positives" : "fixed")}};
  if (m_auto) out["m_auto_by"] = std::string(AutoMByName(m_auto_by));
  return out;
}

namespace {
json Nullable(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
}  // namespace

json CalibrationJson(const SmilesResult& s) {
  json out = {{"min_confidence", s.calibration.min_confidence},
              {"region", std::string(RegionKindName(s.calibration.region))}};
  if (s.estimate) {
    out["estimated_precision"] = {{"value", Nullable(s.estimate->precision)},
                                  {"se", Nullable(s.estimate->precision_se)}};
    out["variety"] = Nullable(s.estimate->variety);
  } else {
    out["estimated_precision"] = nullptr;
    out["variety"] = nullptr;
  }
  if (!s.note.empty()) out["note"] = s.note;
  return out;
}

json SmilePointJson(const SmilesResult& s, std::size_t i) {
  json point = FeaturesToJson(s.points[i].data());
  if (i < s.confidence.size() && i < s.quality.size()) {
    point["confidence"] = s.confidence[i];
    point["quality"] = {{"mean", s.quality[i].mean}, {"sd", s.quality[i].sd}};
  }
  return point;
}

namespace {

// 422 urn:smiled:problem:empty-region: the PVL region itself (field query.level, as before
// issue 13) or the calibrated region (field query.min_confidence, with the level, c and the
// best confidence of the region's cover).
HttpResponse EmptyRegionProblem(const Model& model, int level, const PvlOverrides& overrides,
                                const Calibration& calibration, const Status& s) {
  auto pvl_empty = model.Params(level, overrides);
  std::optional<double> best;
  const bool pvl_region_empty = calibration.region == RegionKind::kPvl &&
                                model.PvlRegionEmpty(level, overrides).value_or(true);
  if (model.perception() && !pvl_region_empty &&
      (calibration.min_confidence > 0 || calibration.region == RegionKind::kPerception)) {
    if (auto b = model.BestConfidence(level, overrides, calibration)) best = *b;
  }
  const char* field = best ? "query.min_confidence" : "query.level";
  HttpResponse r = Problem(422, "Empty region", s.message(), {{field, s.message()}},
                           "urn:smiled:problem:empty-region");
  json members = {{"level", model.labels()[static_cast<std::size_t>(level)]}};
  if (pvl_empty) members["params"] = ParamsJson(*pvl_empty);
  if (best) {
    members["min_confidence"] = calibration.min_confidence;
    members["region"] = std::string(RegionKindName(calibration.region));
    members["best_confidence"] = *best;
  }
  return WithProblemMembers(std::move(r), members);
}

// spread= as a boolean: absent or "false" → false, "true" → true, else the 422.
Parsed<bool> SpreadFor(const HttpRequest& request, std::int64_t count) {
  auto spread = request.Query("spread");
  if (!spread || *spread == "false") return false;
  if (*spread != "true") {
    return Fail(ValidationProblem("invalid spread", {{"query.spread", "must be true or false"}}));
  }
  if (count > kMaxSpreadCount) {
    return Fail(ValidationProblem(
        "spread set too large",
        {{"query.count", fmt::format("must be at most {} with spread=true (its candidate pool "
                                     "is {} draws per point)",
                                     kMaxSpreadCount, kSpreadPoolFactor)}}));
  }
  return true;
}

// Keeps the spread set of `pool` (sampled with kSpreadPoolFactor × count points) in
// selection order; returns its min_distance.
Result<double> KeepSpreadSet(const Model& model, std::size_t count, SmilesResult* pool) {
  const std::size_t n = pool->points.size();
  Eigen::MatrixXd scaled(static_cast<Eigen::Index>(n), 3);
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d raw(pool->points[i][0], pool->points[i][1], pool->points[i][2]);
    scaled.row(static_cast<Eigen::Index>(i)) = model.scaling().Forward(raw).transpose();
  }
  auto chosen = SelectSpread(scaled, count);
  if (!chosen) return tl::unexpected(chosen.error());
  auto pick = [&](auto& v) {
    if (v.size() != n) return;
    std::remove_reference_t<decltype(v)> kept;
    for (std::size_t i : chosen->indices) kept.push_back(std::move(v[i]));
    v = std::move(kept);
  };
  pick(pool->points);
  pick(pool->confidence);
  pick(pool->quality);
  return chosen->min_distance;
}

}  // namespace

Parsed<std::optional<CharacterQuery>> CharacterFor(const HttpRequest& request) {
  auto id = request.Query("character");
  if (!id) {
    if (request.Query("style_radius")) {
      return Fail(ValidationProblem("style_radius needs character",
                                    {{"query.style_radius", "is only accepted with character"}}));
    }
    return std::optional<CharacterQuery>();
  }
  // C0, DEL and C1 (U+0080..U+009F, UTF-8 C2 80..C2 9F) are all control characters.
  bool control = false;
  for (std::size_t i = 0; i < id->size() && !control; ++i) {
    const auto u = static_cast<unsigned char>((*id)[i]);
    const auto next = i + 1 < id->size() ? static_cast<unsigned char>((*id)[i + 1]) : 0;
    control = u < 0x20 || u == 0x7f || (u == 0xc2 && next >= 0x80 && next <= 0x9f);
  }
  if (id->empty() || id->size() > kMaxCharacterIdBytes || control || !IsValidUtf8(*id)) {
    return Fail(ValidationProblem(
        "invalid character",
        {{"query.character", fmt::format("must be 1 to {} bytes of UTF-8 without control "
                                         "characters",
                                         kMaxCharacterIdBytes)}}));
  }
  CharacterQuery q{*id, kDefaultStyleRadius};
  auto radius = QueryDouble(request, "style_radius", 0.0, kMaxStyleRadius, /*min_exclusive=*/true);
  if (!radius) {
    return Fail(ValidationProblem(
        "invalid style_radius",
        {{"query.style_radius",
          fmt::format("must be a number in (0, {}] (scaled space)", kMaxStyleRadius)}}));
  }
  if (*radius) q.style_radius = **radius;
  return std::optional<CharacterQuery>(std::move(q));
}

RegionTest RegionTestOf(std::shared_ptr<const Model> model, int level,
                        const PvlOverrides& overrides, const Calibration& calibration) {
  const bool pvl = calibration.region == RegionKind::kPvl;
  const bool confident =
      calibration.min_confidence > 0 || calibration.region == RegionKind::kPerception;
  const double c = calibration.min_confidence;
  return [model = std::move(model), level, overrides, pvl, confident, c](const double* x) {
    const Eigen::VectorXd& lower = model->data().domain_lower();
    const Eigen::VectorXd& upper = model->data().domain_upper();
    const Eigen::Map<const Eigen::VectorXd> scaled(x, lower.size());
    if ((scaled.array() < lower.array()).any() || (scaled.array() > upper.array()).any()) {
      return false;
    }
    const Eigen::VectorXd raw = model->scaling().Inverse(scaled);
    if (pvl) {
      auto in = model->Predict(level, raw.data(), overrides);
      if (!in || !*in) return false;
    }
    if (!confident) return true;
    auto perceived = model->Perceive(raw.data());
    return perceived && (c <= 0.0 || perceived->confidence[static_cast<std::size_t>(level)] >= c);
  };
}

namespace {

Eigen::MatrixXd ScaledRows(const Model& model, const std::vector<std::array<double, 3>>& raw) {
  Eigen::MatrixXd out(static_cast<Eigen::Index>(raw.size()), 3);
  for (std::size_t i = 0; i < raw.size(); ++i) {
    const Eigen::Vector3d x(raw[i][0], raw[i][1], raw[i][2]);
    out.row(static_cast<Eigen::Index>(i)) = model.scaling().Forward(x).transpose();
  }
  return out;
}

std::array<double, 3> RawOf(const Model& model, const Eigen::VectorXd& scaled) {
  const Eigen::VectorXd raw = model.scaling().Inverse(scaled);
  return {raw(0), raw(1), raw(2)};
}

// character=: the base of the character, then `count` smiles around it within the style
// radius (smiled/character.h). The probe draw of one point validates the parameters and the
// region exactly as a plain call does (the same errors), and gives the calibration, the
// region estimate and the note of the answer.
Result<SmilesResult> SampleCharacter(const std::shared_ptr<const Model>& model, int level,
                                     std::size_t count, std::uint64_t seed,
                                     const PvlOverrides& overrides, const Calibration& calibration,
                                     const CharacterQuery& q, CharacterSmiles* info) {
  auto probe = model->Sample(level, 1, kCharacterPoolSeed, overrides, calibration);
  if (!probe) return tl::unexpected(probe.error());
  SmilesResult out = std::move(*probe);
  out.seed = seed;
  auto base = CharacterBaseOf(model, level, q.id, overrides, out.calibration);
  if (!base) return tl::unexpected(base.error());
  const RegionTest inside = RegionTestOf(model, level, overrides, out.calibration);
  JitterOptions options;
  options.radius = q.style_radius;
  options.count = count;
  Rng rng = MakeRng(seed, CharacterHash(q.id, out.label));
  auto jitter = SampleAroundBase(base->point, model->data().domain_lower(),
                                 model->data().domain_upper(), inside, options, rng);
  if (!jitter) return tl::unexpected(jitter.error());
  out.points.clear();
  out.confidence.clear();
  out.quality.clear();
  for (Eigen::Index i = 0; i < jitter->points.rows(); ++i) {
    out.points.push_back(RawOf(*model, jitter->points.row(i).transpose()));
    if (!model->perception()) continue;
    auto perceived = model->Perceive(out.points.back().data());
    if (!perceived) return tl::unexpected(perceived.error());
    out.quality.push_back(perceived->quality);
    out.confidence.push_back(perceived->confidence[static_cast<std::size_t>(level)]);
  }
  out.acceptance_rate = jitter->acceptance_rate;
  out.proposals = jitter->proposals;
  info->id = q.id;
  info->style_radius = q.style_radius;
  info->anchor = RawOf(*model, base->anchor);
  info->base = RawOf(*model, base->point);
  info->projected = base->projected;
  info->distance = base->distance;
  info->proposals = jitter->proposals;
  info->fell_back = jitter->fell_back;
  info->note = jitter->message;
  return out;
}

}  // namespace

Result<CharacterBase> CharacterBaseOf(const std::shared_ptr<const Model>& model, int level,
                                      std::string_view id, const PvlOverrides& overrides,
                                      const Calibration& calibration) {
  if (level < 0 || level >= static_cast<int>(model->labels().size())) {
    return tl::unexpected(Status::InvalidArgument("level out of range", "level"));
  }
  const RegionTest inside = RegionTestOf(model, level, overrides, calibration);
  const std::string& label = model->labels()[static_cast<std::size_t>(level)];
  const Eigen::VectorXd anchor = CharacterAnchor(
      CharacterHash(id, label), model->data().domain_lower(), model->data().domain_upper());
  Eigen::MatrixXd pool;
  if (!inside(anchor.data())) {
    auto drawn =
        model->Sample(level, kCharacterPoolSize, kCharacterPoolSeed, overrides, calibration);
    if (!drawn) return tl::unexpected(drawn.error());
    pool = ScaledRows(*model, drawn->points);
  }
  return CharacterBaseFrom(anchor, pool, inside);
}

json CharacterJson(const Generated& g) {
  if (!g.character) return json::object();
  const CharacterSmiles& c = *g.character;
  json out = {{"id", c.id},
              {"base", FeaturesToJson(c.base.data())},
              {"anchor", FeaturesToJson(c.anchor.data())},
              {"base_rule", c.projected ? "nearest" : "anchor"},
              {"distance", c.distance},
              {"style_radius", c.style_radius},
              {"proposals", c.proposals},
              {"fallback", c.fell_back}};
  if (!c.note.empty()) out["note"] = c.note;
  return {{"character", std::move(out)}};
}

json SpreadJson(const Generated& g) {
  if (!g.spread) return json::object();
  return {{"spread", true},
          {"min_distance", std::isfinite(g.min_distance) ? json(g.min_distance) : json(nullptr)}};
}

Parsed<Generated> GenerateSmiles(const HttpRequest& request, const ApiContext& c) {
  auto model = ModelFor(request, c);
  if (!model) return Fail(model.error());
  auto level = LevelFor(request, **model);
  if (!level) return Fail(level.error());
  auto count = QueryInt(request, "count", 1, kMaxCount);
  if (!count) return Fail(ProblemFromStatus(count.error()));
  auto seed = QueryUint64(request, "seed");
  if (!seed) return Fail(ProblemFromStatus(seed.error()));
  auto spread = SpreadFor(request, count->value_or(1));
  if (!spread) return Fail(spread.error());
  auto character = CharacterFor(request);
  if (!character) return Fail(character.error());
  if (*character && *spread) {
    return Fail(
        ValidationProblem("spread=true cannot be combined with character",
                          {{"query.spread",
                            "cannot be true with character (a character's smiles stay within "
                            "style_radius of its base)"}}));
  }
  auto overrides = OverridesFor(request, /*with_m=*/true);
  if (!overrides) return Fail(overrides.error());
  auto by = AutoMByFor(request);
  if (!by) return Fail(by.error());
  auto calibration = CalibrationFor(request, c);
  if (!calibration) return Fail(calibration.error());
  const bool m_auto = overrides->m_auto;
  if (m_auto) {
    auto m = (*model)->AutoM(*level, *overrides, kDefaultPrecisionFloor, *by);
    if (!m) {
      const Status& s = m.error();
      if (s.code() == StatusCode::kFailedPrecondition) {
        return Fail(ValidationProblem(s.message(), {{"query.m", s.message()}}));
      }
      return Fail(ProblemFromStatus(s.WithFieldPrefix("query")));
    }
    overrides->m = *m;
    overrides->m_auto = false;
  }
  if (!*seed && !c.seeds) {
    return Fail(ProblemFromStatus(Status::Internal("no seed source is wired (ApiContext::seeds)")));
  }
  const std::uint64_t chosen = *seed ? **seed : SeedBits(c.seeds());
  const auto wanted = static_cast<std::size_t>(count->value_or(1));
  CharacterSmiles drawn_character;
  auto sampled = *character
                     ? SampleCharacter(*model, *level, wanted, chosen, *overrides, *calibration,
                                       **character, &drawn_character)
                     : (*model)->Sample(*level, *spread ? wanted * kSpreadPoolFactor : wanted,
                                        chosen, *overrides, *calibration);
  if (!sampled) {
    const Status& s = sampled.error();
    if (s.code() == StatusCode::kFailedPrecondition) {
      return Fail(EmptyRegionProblem(**model, *level, *overrides, *calibration, s));
    }
    if (s.code() == StatusCode::kInvalidArgument) {
      return Fail(ProblemFromStatus(s.WithFieldPrefix("query")));
    }
    return Fail(ProblemFromStatus(s));
  }
  sampled->m_auto = m_auto;
  Generated out{*model, std::move(*sampled), *by};
  if (*character) out.character = std::move(drawn_character);
  if (*spread) {
    auto d = KeepSpreadSet(**model, wanted, &out.result);
    if (!d) return Fail(ProblemFromStatus(d.error()));
    out.spread = true;
    out.min_distance = *d;
  }
  return out;
}

}  // namespace smiled::server
