#include "server/api/generation.h"

#include <fmt/format.h>

namespace smiled::server {

using nlohmann::json;

Parsed<std::shared_ptr<const Model>> ModelFor(const HttpRequest& request, Trainer& trainer) {
  auto version = QueryInt(request, "model_version", 1, std::numeric_limits<std::int64_t>::max());
  if (!version) return Fail(ProblemFromStatus(version.error()));
  if (*version) {
    auto model = trainer.Version(**version);
    if (!model) {
      if (model.error().code() == StatusCode::kNotFound) {
        return Fail(Problem(404, "Not Found", fmt::format("no model version {}", **version),
                            {{"query.model_version", "no such version"}}));
      }
      return Fail(ProblemFromStatus(model.error()));
    }
    return *model;
  }
  auto current = trainer.Current();
  if (!current) {
    const TrainingStatus status = trainer.status();
    std::string why = "no model has been published yet";
    if (status.last_attempt && !status.last_attempt->reason.empty()) {
      why += ": " + status.last_attempt->reason;
    }
    HttpResponse r = Problem(503, "No model", why, {}, "urn:smiled:problem:no-model");
    r.headers.emplace_back("Retry-After", "5");
    return Fail(std::move(r));
  }
  return current;
}

Parsed<int> LevelFor(const HttpRequest& request, const Model& model) {
  auto level = request.Query("level");
  if (!level) return Fail(ValidationProblem("level is required", {{"query.level", "is required"}}));
  auto index = model.ResolveLevel(*level);
  if (!index) return Fail(ProblemFromStatus(index.error().WithFieldPrefix("query")));
  return *index;
}

Parsed<PvlOverrides> OverridesFor(const HttpRequest& request, bool with_m) {
  PvlOverrides o;
  if (with_m) {
    auto m = QueryInt(request, "m", 1, 1000000);
    if (!m) return Fail(ProblemFromStatus(m.error()));
    if (*m) o.m = static_cast<int>(**m);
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

json ParamsJson(const PvlParams& p) {
  return {{"m", p.m}, {"r", p.r}, {"n", p.n}, {"t", p.t}, {"r_rule", p.r_auto ? "auto" : "fixed"}};
}

Parsed<Generated> GenerateSmiles(const HttpRequest& request, Trainer& trainer) {
  auto model = ModelFor(request, trainer);
  if (!model) return Fail(model.error());
  auto level = LevelFor(request, **model);
  if (!level) return Fail(level.error());
  auto count = QueryInt(request, "count", 1, kMaxCount);
  if (!count) return Fail(ProblemFromStatus(count.error()));
  auto seed = QueryUint64(request, "seed");
  if (!seed) return Fail(ProblemFromStatus(seed.error()));
  auto overrides = OverridesFor(request, /*with_m=*/true);
  if (!overrides) return Fail(overrides.error());
  auto sampled = (*model)->Sample(*level, static_cast<std::size_t>(count->value_or(1)),
                                  seed->value_or(FreshSeed()), *overrides);
  if (!sampled) {
    const Status& s = sampled.error();
    if (s.code() == StatusCode::kFailedPrecondition) {
      HttpResponse r = Problem(422, "Empty region", s.message(), {{"query.level", s.message()}},
                               "urn:smiled:problem:empty-region");
      return Fail(std::move(r));
    }
    if (s.code() == StatusCode::kInvalidArgument) {
      return Fail(ProblemFromStatus(s.WithFieldPrefix("query")));
    }
    return Fail(ProblemFromStatus(s));
  }
  return Generated{*model, std::move(*sampled)};
}

}  // namespace smiled::server
