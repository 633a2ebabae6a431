// GET /v1/model/calibration[?model_version=]: the perception model's closed-form
// leave-one-out diagnostics per used face (DESIGN §11; Rasmussen & Williams §5.4.2), what
// the dashboard's calibration plot draws: each face's observed mean y_i with its se, and
// the LOO posterior mean μ_−i and sd σ_−i (σ_−i includes the face's own noise), plus the
// LOO RMSE and the share of faces inside their LOO 90 % interval.
//
// Errors, as the other model routes: 503 no-model (with Retry-After) before the first
// publish, 404 for an unknown model_version, 409 no-perception-model for a version without
// one (an old document, or a fit that failed), 422 for an unknown query parameter.
#include <cmath>
#include <cstddef>
#include <memory>
#include <string>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "server/api/api.h"
#include "server/api/api_util.h"
#include "server/api/generation.h"

namespace smiled::server {
namespace {

using nlohmann::json;

// z of a central 90 % normal interval (LooDiagnostics::coverage90 uses the same).
constexpr double kZ90 = 1.6448536269514722;

json NumberOrNull(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

HttpResponse GetCalibration(const HttpRequest& req, const ApiContext& c) {
  if (Status s = CheckQuery(req, {"model_version"}); !s.ok()) return ProblemFromStatus(s);
  auto model = ModelFor(req, c);
  if (!model) return model.error();
  const PerceptionModel* perception = (*model)->perception();
  if (!perception) {
    return Problem(409, "No perception model",
                   fmt::format("model version {} has no perception model ({}); retrain to get one",
                               (*model)->version(), (*model)->document().perception_note),
                   {}, "urn:smiled:problem:no-perception-model");
  }
  const std::shared_ptr<const LooDiagnostics> kept = (*model)->LeaveOneOut();
  const LooDiagnostics& loo = *kept;               // not null: the model has a perception model
  const auto& faces = (*model)->document().faces;  // the GP's rows, in this order
  const auto& labels = (*model)->labels();
  json rows = json::array();
  for (std::size_t i = 0; i < faces.size() && static_cast<Eigen::Index>(i) < loo.mean.size(); ++i) {
    const ModelFace& f = faces[i];
    const auto k = static_cast<Eigen::Index>(i);
    const bool in_range = f.bin >= 0 && static_cast<std::size_t>(f.bin) < labels.size();
    const double mean = loo.mean(k);
    const double sd = loo.sd(k);
    rows.push_back(
        {{"id", f.id},
         {"bin", in_range ? json(labels[static_cast<std::size_t>(f.bin)]) : json(nullptr)},
         {"observed", {{"mean", f.mean}, {"se", NumberOrNull(f.se)}}},
         {"loo",
          {{"mean", NumberOrNull(mean)},
           {"sd", NumberOrNull(sd)},
           {"lower90", NumberOrNull(mean - kZ90 * sd)},
           {"upper90", NumberOrNull(mean + kZ90 * sd)}}},
         {"inside90", std::abs(f.mean - mean) <= kZ90 * sd}});
  }
  return JsonReply(200, {{"model_version", (*model)->version()},
                         {"faces", std::move(rows)},
                         {"rmse", NumberOrNull(loo.rmse)},
                         {"coverage90", NumberOrNull(loo.coverage90)},
                         {"interval", 0.9}});
}

}  // namespace

void RegisterCalibrationRoutes(HttpServer& server, const ApiContext& context) {
  server.Route("GET", "/v1/model/calibration",
               RouteOptions{Role::kNone, 0, "/v1/model/calibration"},
               [context](const HttpRequest& r) { return GetCalibration(r, context); });
}

}  // namespace smiled::server
