// The model and generation routes: GET /v1/model, /v1/model/versions[/{v}],
// POST /v1/model/retrain, GET /v1/model/tradeoff, GET /v1/smiles (DESIGN §6).
#include <cmath>
#include <memory>
#include <string>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "server/api/api.h"
#include "server/api/api_util.h"
#include "server/api/generation.h"
#include "server/api/replication.h"
#include "server/model/model_json.h"
#include "server/trainer/trainer_json.h"

namespace smiled::server {
namespace {

using nlohmann::json;

json Nullable(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

// The stored document with "training" appended (the document is our own JSON object).
std::string WithTraining(const std::string& document, const TrainingStatus& status) {
  std::string out = document;
  while (!out.empty() && out.back() != '}') out.pop_back();
  if (out.empty()) return document;
  out.pop_back();
  out += ",\"training\":";
  out += TrainingStatusToJson(status).dump();
  out += '}';
  return out;
}

class ModelRoutes {
 public:
  explicit ModelRoutes(const ApiContext& c) : c_(c) {}

  HttpResponse GetModel(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    auto model = c_.models->Current();
    if (!model) return NoModelProblem(c_);
    std::string body = WithReplication(WithTraining(model->json(), TrainingStatusOf(c_)), c_);
    // The body changes with the training status too, so the ETag is of the body itself.
    const std::string etag = fmt::format("\"m{}-{}\"", model->version(), StableHash(body));
    HttpResponse r = HttpResponse::Json(200, std::move(body));
    if (MatchesIfNoneMatch(req, etag)) {
      r = HttpResponse::Text(304, "application/json", "");
    }
    r.headers.emplace_back("ETag", etag);
    r.headers.emplace_back("Cache-Control", "no-cache");
    return r;
  }

  HttpResponse ListVersions(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    auto versions = c_.store->ListModels();
    if (!versions) return ProblemFromStatus(versions.error());
    const auto current = c_.models->Current();
    json list = json::array();
    for (auto it = versions->rbegin(); it != versions->rend(); ++it) {
      list.push_back({{"version", it->version},
                      {"created_at", it->created_at},
                      {"fingerprint", it->fingerprint},
                      {"current", current && current->version() == it->version}});
    }
    return JsonReply(200, {{"versions", std::move(list)},
                           {"training", TrainingStatusToJson(TrainingStatusOf(c_))}});
  }

  HttpResponse GetVersion(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    const std::string& text = req.path_params.at(0);
    auto parsed = ParseModelVersion(text, "path.v");
    if (!parsed)
      return ValidationProblem("invalid version", {{"path.v", parsed.error().message()}});
    const std::int64_t v = *parsed;
    auto record = c_.store->GetModel(v);
    if (!record) return ProblemFromStatus(record.error());
    // A row that no longer parses (a damaged database) is never served as a 200 cached for
    // ever: a 500 problem, as a pinned ?model_version= of it gets.
    if (auto doc = ParseModelDocument(record->json); !doc) return ProblemFromStatus(doc.error());
    // Versions are immutable: a strong ETag from version + fingerprint + lineage, cacheable for
    // ever (DESIGN §10: replicas fetch snapshots through ordinary HTTP caching).
    const std::string etag =
        SnapshotEtag(record->version, record->fingerprint, c_.store->lineage());
    if (MatchesIfNoneMatch(req, etag)) {
      HttpResponse r = HttpResponse::Text(304, "application/json", "");
      r.headers.emplace_back("ETag", etag);
      r.headers.emplace_back(kLineageHeader, c_.store->lineage());
      return r;
    }
    HttpResponse r = HttpResponse::Json(200, record->json);
    r.headers.emplace_back("ETag", etag);
    r.headers.emplace_back(kLineageHeader, c_.store->lineage());
    r.headers.emplace_back("Cache-Control", "public, max-age=31536000, immutable");
    return r;
  }

  HttpResponse Retrain(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    const TrainingAttempt a = c_.trainer->RetrainNow("manual", /*force=*/false);
    const auto model = c_.models->Current();
    const bool published = a.outcome == TrainOutcome::kPublished;
    if (published || (a.outcome == TrainOutcome::kUnchanged && model)) {
      return HttpResponse::Json(published ? 201 : 200,
                                WithTraining(model->json(), c_.trainer->status()));
    }
    json members = {{"training", TrainingStatusToJson(c_.trainer->status())}};
    if (a.outcome == TrainOutcome::kDataProblem) {
      // A property of the stored faces (issue 19): not transient, so no 503; the previous
      // model, if any, keeps serving.
      members["face_ids"] = a.faces;
      members["face_count"] = a.faces_total;
      return WithProblemMembers(
          Problem(409, "Data problem", a.reason, {}, "urn:smiled:problem:data"), members);
    }
    if (a.outcome == TrainOutcome::kCancelled) {  // a shutdown: another instance may take it
      HttpResponse r = WithProblemMembers(Problem(503, "Training cancelled", a.reason), members);
      r.headers.emplace_back("Retry-After", "1");
      return r;
    }
    const bool insignificant =
        a.outcome == TrainOutcome::kInsignificant || a.outcome == TrainOutcome::kNoData;
    HttpResponse r =
        Problem(insignificant ? 409 : 503, insignificant ? "Insignificant" : "Training failed",
                a.reason, {}, insignificant ? "urn:smiled:problem:insignificant" : "about:blank");
    return WithProblemMembers(std::move(r), members);
  }

  HttpResponse Tradeoff(const HttpRequest& req) const {
    if (Status s = CheckQuery(
            req, {"level", "m_min", "m_max", "precision_floor", "model_version", "r", "n", "t"});
        !s.ok()) {
      return ProblemFromStatus(s);
    }
    auto model = ModelFor(req, c_);
    if (!model) return model.error();
    auto level = LevelFor(req, **model);
    if (!level) return level.error();
    auto m_min = QueryInt(req, "m_min", 1, 1000);
    if (!m_min) return ProblemFromStatus(m_min.error());
    auto m_max = QueryInt(req, "m_max", 1, 1000);
    if (!m_max) return ProblemFromStatus(m_max.error());
    auto floor = QueryDouble(req, "precision_floor", 0.0, 1.0);
    if (!floor) return ProblemFromStatus(floor.error());
    auto overrides = OverridesFor(req, /*with_m=*/false);
    if (!overrides) return overrides.error();
    const int lo = static_cast<int>(m_min->value_or(1));
    int positives = 0;
    for (const ModelFace& f : (*model)->document().faces) positives += f.bin == *level ? 1 : 0;
    // Default m_max: the level's positives (beyond that every m keeps all), at least lo, and
    // at most 100 values of m.
    const int hi =
        static_cast<int>(m_max->value_or(std::max(lo, std::min({positives, 1000, lo + 99}))));
    if (hi < lo) {
      return ValidationProblem("m_max < m_min", {{"query.m_max", "must be at least m_min"}});
    }
    if (hi - lo + 1 > 100) {
      return ValidationProblem("at most 100 values of m per request",
                               {{"query.m_max", "m_max - m_min must be below 100"}});
    }
    auto result =
        (*model)->Tradeoff(*level, lo, hi, *overrides, floor->value_or(kDefaultPrecisionFloor));
    if (!result) return ProblemFromStatus(result.error());
    const TradeoffResult& holdout = (*result)->holdout;
    const std::vector<RegionEstimate>& estimated = (*result)->estimated;
    json points = json::array();
    for (std::size_t i = 0; i < holdout.curve.size(); ++i) {
      const TradeoffPoint& p = holdout.curve[i];
      json point = {{"m", p.m},
                    {"precision", Nullable(p.precision)},
                    {"variety", Nullable(p.variety)},
                    {"predicted_positive", p.predicted_positive},
                    {"true_positive", p.true_positive},
                    {"empty_folds", p.empty_folds}};
      // DESIGN §11: the full-data classifier's region at this m (region = pvl, c = 0).
      point["estimated"] = i < estimated.size() ? EstimateToJson(estimated[i]) : json(nullptr);
      points.push_back(std::move(point));
    }
    const auto optional_m = [](const std::optional<int>& m) {
      return m ? json(*m) : json(nullptr);
    };
    const PvlParams& params = holdout.params;
    json body = {{"model_version", (*model)->version()},
                 {"level", (*model)->labels()[static_cast<std::size_t>(*level)]},
                 {"params", {{"r", params.r}, {"n", params.n}, {"t", params.t}}},
                 {"precision_floor", floor->value_or(kDefaultPrecisionFloor)},
                 {"folds", holdout.folds},
                 {"points", std::move(points)},
                 {"auto_m", optional_m(holdout.auto_m)},
                 {"auto_m_estimated", optional_m((*result)->auto_m_estimated)},
                 {"estimate_samples", kTradeoffEstimateSamples},
                 // The whole computation (regression: only the hold-one-out part was
                 // reported, under 1 s of a 40 s curve), then its two parts.
                 {"seconds", holdout.seconds + (*result)->estimated_seconds},
                 {"holdout_seconds", holdout.seconds},
                 {"estimated_seconds", (*result)->estimated_seconds}};
    if (!(*result)->estimated_message.empty())
      body["estimated_note"] = (*result)->estimated_message;
    return JsonReply(200, body);
  }

  HttpResponse Smiles(const HttpRequest& req) const {
    if (Status s = CheckQuery(
            req, {"level", "count", "seed", "m", "r", "n", "t", "m_auto_by", "min_confidence",
                  "region", "model_version", "spread", "character", "style_radius"});
        !s.ok()) {
      return ProblemFromStatus(s);
    }
    auto generated = GenerateSmiles(req, c_);
    if (!generated) return generated.error();
    const SmilesResult& s = generated->result;
    json points = json::array();
    for (std::size_t i = 0; i < s.points.size(); ++i) points.push_back(SmilePointJson(s, i));
    json body = {{"model_version", generated->model->version()},
                 {"level", s.label},
                 {"level_index", s.level},
                 {"seed", s.seed},
                 {"params", ParamsJson(s.params, s.m_auto, generated->m_auto_by)},
                 {"acceptance_rate", s.acceptance_rate},
                 {"points", std::move(points)}};
    body.update(CalibrationJson(s));
    body.update(SpreadJson(*generated));
    body.update(CharacterJson(*generated));
    return JsonReply(200, body);
  }

  static void Register(HttpServer& server, const std::shared_ptr<ModelRoutes>& self) {
    auto route = [&](const char* method, const char* pattern, const char* name, Role role,
                     HttpResponse (ModelRoutes::*fn)(const HttpRequest&) const) {
      server.Route(method, pattern, RouteOptions{role, 0, name},
                   [self, fn](const HttpRequest& r) { return ((*self).*fn)(r); });
    };
    route("GET", "/v1/model", "/v1/model", Role::kNone, &ModelRoutes::GetModel);
    route("GET", "/v1/model/versions", "/v1/model/versions", Role::kNone,
          &ModelRoutes::ListVersions);
    route("GET", "/v1/model/versions/([^/]+)", "/v1/model/versions/{v}", Role::kNone,
          &ModelRoutes::GetVersion);
    route("POST", "/v1/model/retrain", "/v1/model/retrain", Role::kAdmin, &ModelRoutes::Retrain);
    route("GET", "/v1/model/tradeoff", "/v1/model/tradeoff", Role::kNone, &ModelRoutes::Tradeoff);
    route("GET", "/v1/smiles", "/v1/smiles", Role::kClient, &ModelRoutes::Smiles);
  }

 private:
  ApiContext c_;
};

}  // namespace

void RegisterModelRoutes(HttpServer& server, const ApiContext& context) {
  ModelRoutes::Register(server, std::make_shared<ModelRoutes>(context));
}

}  // namespace smiled::server
