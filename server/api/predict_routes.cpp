// The perception routes (DESIGN §11): GET /v1/predict?lip_corner_angle=&lip_corner_extension=
// &dental_show= and POST /v1/predict {"points": [...]} (up to kMaxPredictPoints) answer the
// perception model's posterior quality {mean, sd} and the confidence of every level at a
// facial-space point. Bounds are those of a stimulus face (kFeatureBounds). A model version
// without a perception model (an old document) answers 409 no-perception-model.
#include <memory>
#include <string>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "server/api/api.h"
#include "server/api/api_util.h"
#include "server/api/generation.h"
#include "server/model/model_json.h"

namespace smiled::server {
namespace {

using nlohmann::json;

// Largest batch of POST /v1/predict, and its body cap (a point is about 100 bytes).
constexpr std::size_t kMaxPredictPoints = 1000;
constexpr std::size_t kMaxPredictBodyBytes = 256 * 1024;

// {"point", "quality": {mean, sd}, "confidence": {label: c}, "level": the likeliest label}.
json PredictionJson(const Model& model, const double raw[3], const PointPerception& p) {
  json confidence = json::object();
  std::size_t best = 0;
  for (std::size_t level = 0; level < p.confidence.size(); ++level) {
    confidence[model.labels()[level]] = p.confidence[level];
    if (p.confidence[level] > p.confidence[best]) best = level;
  }
  return {{"point", FeaturesToJson(raw)},
          {"quality", {{"mean", p.quality.mean}, {"sd", p.quality.sd}}},
          {"confidence", std::move(confidence)},
          {"level", model.labels()[best]}};
}

HttpResponse NoPerceptionProblem(const Model& model) {
  const std::string detail =
      fmt::format("model version {} has no perception model ({}); retrain to get one",
                  model.version(), model.document().perception_note);
  return Problem(409, "No perception model", detail, {}, "urn:smiled:problem:no-perception-model");
}

class PredictRoutes {
 public:
  explicit PredictRoutes(const ApiContext& c) : c_(c) {}

  HttpResponse Get(const HttpRequest& req) const {
    if (Status s = CheckQuery(
            req, {"lip_corner_angle", "lip_corner_extension", "dental_show", "model_version"});
        !s.ok()) {
      return ProblemFromStatus(s);
    }
    auto model = ModelFor(req, c_);
    if (!model) return model.error();
    double raw[3];
    std::vector<FieldError> errors;
    for (int i = 0; i < 3; ++i) {
      const std::string name(kFeatureNames[static_cast<std::size_t>(i)]);
      const FeatureBound& b = kFeatureBounds[i];
      auto v = QueryDouble(req, name, b.lower, b.upper);
      if (!v) {
        errors.push_back({"query." + name, v.error().message() + b.unit});
      } else if (!*v) {
        errors.push_back({"query." + name, "is required"});
      } else {
        raw[i] = **v;
      }
    }
    if (!errors.empty()) return ValidationProblem("invalid point", std::move(errors));
    if (!(*model)->perception()) return NoPerceptionProblem(**model);
    auto p = (*model)->Perceive(raw);
    if (!p) return ProblemFromStatus(p.error());
    json body = PredictionJson(**model, raw, *p);
    body["model_version"] = (*model)->version();
    return JsonReply(200, body);
  }

  HttpResponse Post(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {"model_version"}); !s.ok()) return ProblemFromStatus(s);
    auto body = ParseJsonObject(req);
    if (!body) return body.error();
    if (Status s = CheckFields(*body, "", {"points"}); !s.ok()) return ProblemFromStatus(s);
    auto it = body->find("points");
    if (it == body->end() || !it->is_array()) {
      return ValidationProblem("points is required", {{"points", "must be an array of points"}});
    }
    if (it->empty() || it->size() > kMaxPredictPoints) {
      return ValidationProblem(
          "too many or no points",
          {{"points", fmt::format("must hold 1 to {} points", kMaxPredictPoints)}});
    }
    std::vector<std::array<double, 3>> points(it->size());
    std::vector<FieldError> errors;
    for (std::size_t i = 0; i < it->size() && errors.size() < 100; ++i) {
      if (Status s = FaceFeaturesFromJson((*it)[i], Index("points", i), points[i].data());
          !s.ok()) {
        errors.push_back({s.field(), s.message()});
      }
    }
    if (!errors.empty()) return ValidationProblem("invalid points", std::move(errors));
    auto model = ModelFor(req, c_);
    if (!model) return model.error();
    if (!(*model)->perception()) return NoPerceptionProblem(**model);
    json predictions = json::array();
    for (const auto& point : points) {
      auto p = (*model)->Perceive(point.data());
      if (!p) return ProblemFromStatus(p.error());
      predictions.push_back(PredictionJson(**model, point.data(), *p));
    }
    return JsonReply(
        200, {{"model_version", (*model)->version()}, {"predictions", std::move(predictions)}});
  }

  static void Register(HttpServer& server, const std::shared_ptr<PredictRoutes>& self) {
    server.Route("GET", "/v1/predict", RouteOptions{Role::kClient, 0, "/v1/predict"},
                 [self](const HttpRequest& r) { return self->Get(r); });
    server.Route("POST", "/v1/predict",
                 RouteOptions{Role::kClient, kMaxPredictBodyBytes, "/v1/predict"},
                 [self](const HttpRequest& r) { return self->Post(r); });
  }

 private:
  ApiContext c_;
};

}  // namespace

void RegisterPredictRoutes(HttpServer& server, const ApiContext& context) {
  PredictRoutes::Register(server, std::make_shared<PredictRoutes>(context));
}

}  // namespace smiled::server
