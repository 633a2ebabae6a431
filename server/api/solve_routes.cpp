// The solve routes (DESIGN §5, §6; proto/openapi.json): POST /v1/rigs/{id}/solve,
// POST /v1/solve (rig inline) and GET /v1/rigs/{id}/smiles (sample + solve: the runtime call
// of a game).
//
// Handlers parse and validate everything first (rig_request.h: 422 listing the bad fields),
// then call the rig cache and core's BlendshapeSolver (rig_solve.h), then serialise. The
// solve is deterministic (fixed solver seed, no state shared between requests), so the same
// rig, options, model version and seed give byte-identical answers on any thread and across
// restarts.
#include <algorithm>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "server/api/api_util.h"
#include "server/api/generation.h"
#include "server/api/rig_request.h"
#include "server/api/rig_solve.h"
#include "server/model/model_json.h"
#include "server/rigs/rig_cache.h"

namespace smiled::server::rig_api {
namespace {

using nlohmann::json;

// The requested shapes, or the default set plus the shapes of any tied pair the client
// named (a name the rig lacks is left to ResolveOptions, which reports it once, as a name of
// the pair).
void DefaultBlendshapes(const Rig& rig, SolveOptionsInput* input) {
  if (input->blendshapes) return;
  input->blendshapes = DefaultSmileShapes(rig);
  for (const auto& pair : input->symmetric) {
    for (const NamedField& n : pair) {
      if (FindBlendshape(rig, n.name) < 0) continue;
      const bool listed = std::any_of(input->blendshapes->begin(), input->blendshapes->end(),
                                      [&](const NamedField& b) { return b.name == n.name; });
      if (!listed) input->blendshapes->push_back(n);
    }
  }
}

// No options: the default smile solve (issue 20). Options: exactly the solve of before,
// with the default set of DefaultBlendshapes() when the options name no shapes (GET smiles)
// or every shape (POST: ResolveOptions leaves the subset empty). `registered`: the rig's
// registration when it has one (its solver pool then serves the default smile solve).
Parsed<std::vector<SolvedPoint>> SolveTargets(const Rig& rig, const RegisteredRig* registered,
                                              SolveOptionsInput input, const Eigen::Vector3d& scale,
                                              std::span<const FeatureVector> targets,
                                              Errors* errors, bool smiles_route,
                                              std::span<const SideTargets> sides = {}) {
  CheckSideTargets(rig, input.given, sides, errors);
  if (!input.given) {
    if (!errors->empty()) return Fail(errors->Reply("request"));
    if (registered != nullptr) return SolveDefaultSmiles(*registered, scale, targets, sides);
    return SolveDefaultSmiles(rig, scale, targets, sides);
  }
  if (smiles_route) DefaultBlendshapes(rig, &input);
  SolverOptions options = ResolveOptions(input, rig, scale, errors);
  if (!errors->empty()) return Fail(errors->Reply("request"));
  return SolveAll(rig, options, targets, sides);
}

class SolveRoutes {
 public:
  explicit SolveRoutes(const ApiContext& c) : c_(c) {}

  HttpResponse Solve(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    auto rig = LookupRig(*c_.rigs, req);
    if (!rig) return rig.error();
    auto body = ParseJsonObject(req);
    if (!body) return body.error();
    Errors errors;
    if (Status s = CheckFields(*body, "", {"targets", "options"}); !s.ok()) errors.Add(s);
    return SolveBody(*(*rig)->rig, rig->get(), *body, &errors);
  }

  HttpResponse SolveInline(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    auto body = ParseJsonObject(req);
    if (!body) return body.error();
    Errors errors;
    if (Status s = CheckFields(*body, "", {"rig", "targets", "options"}); !s.ok()) errors.Add(s);
    auto it = body->find("rig");
    if (it == body->end()) {
      errors.Add("rig", "is required");
      return errors.Reply("request");
    }
    auto rig = ParseRigObject(*it, "rig", "request");
    if (!rig) return rig.error();
    // The same checks a registered rig passes (defined neutral features).
    const Eigen::VectorXd zero =
        Eigen::VectorXd::Zero(static_cast<Eigen::Index>(rig->blendshapes.size()));
    if (auto neutral = RigFeatures(*rig, zero); !neutral) {
      errors.Add("rig.control_points",
                 "the neutral face has no features: " + neutral.error().message());
    }
    return SolveBody(*rig, nullptr, *body, &errors);
  }

  HttpResponse Smiles(const HttpRequest& req) const {
    if (Status s = CheckQuery(
            req, {"level", "count", "seed", "m", "r", "n", "t", "m_auto_by", "min_confidence",
                  "region", "model_version", "regularization", "max_iterations", "blendshapes",
                  "symmetric", "spread", "character", "style_radius"});
        !s.ok()) {
      return ProblemFromStatus(s);
    }
    auto rig = LookupRig(*c_.rigs, req);
    if (!rig) return rig.error();
    Errors errors;
    SolveOptionsInput input = ParseOptionsQuery(req, &errors);
    if (!errors.empty()) return errors.Reply("query");
    auto generated = GenerateSmiles(req, c_);
    if (!generated) return generated.error();
    const Rig& r = *(*rig)->rig;
    const SmilesResult& s = generated->result;
    std::vector<FeatureVector> targets;
    targets.reserve(s.points.size());
    for (const auto& p : s.points) targets.emplace_back(p[0], p[1], p[2]);
    auto solved = SolveTargets(r, rig->get(), input, FeatureScale(generated->model.get()), targets,
                               &errors, true);
    if (!errors.empty()) return errors.Reply("query");
    if (!solved) return solved.error();
    // Written as text (SolutionWriter): the same bytes as dumping the document.
    SolutionWriter writer(r);
    std::string smiles = "[";
    SampleMembers sample;
    for (std::size_t i = 0; i < targets.size(); ++i) {
      sample.point = targets[i];
      sample.scored = i < s.confidence.size() && i < s.quality.size();  // DESIGN §11
      if (sample.scored) {
        sample.confidence = s.confidence[i];
        sample.quality_mean = s.quality[i].mean;
        sample.quality_sd = s.quality[i].sd;
      }
      if (i > 0) smiles += ',';
      writer.Append((*solved)[i], &sample, &smiles);
    }
    smiles += ']';
    json body = {{"model_version", generated->model->version()},
                 {"level", s.label},
                 {"seed", s.seed},
                 {"rig", (*rig)->id},
                 {"params", ParamsJson(s.params, s.m_auto, generated->m_auto_by)},
                 {"acceptance_rate", s.acceptance_rate}};
    body.update(CalibrationJson(s));
    body.update(SpreadJson(*generated));
    body.update(CharacterJson(*generated));
    std::string text = JsonObjectWith(body, "smiles", smiles);
    return HttpResponse::Json(200, std::move(text));
  }

 private:
  HttpResponse SolveBody(const Rig& rig, const RegisteredRig* registered, const json& body,
                         Errors* errors) const {
    std::vector<SideTargets> sides;
    std::vector<FeatureVector> targets = ParseTargets(body, errors, &sides);
    SolveOptionsInput input;
    if (auto it = body.find("options"); it != body.end()) {
      input = ParseOptionsJson(*it, "options", errors);
    }
    if (!errors->empty()) return errors->Reply("request");
    const std::shared_ptr<const Model> model = c_.models ? c_.models->Current() : nullptr;
    auto solved = SolveTargets(rig, registered, input, FeatureScale(model.get()), targets, errors,
                               false, sides);
    if (!errors->empty()) return errors->Reply("request");
    if (!solved) return solved.error();
    SolutionWriter writer(rig);
    std::string solutions = "[";
    for (std::size_t i = 0; i < solved->size(); ++i) {
      if (i > 0) solutions += ',';
      writer.Append((*solved)[i], nullptr, &solutions);
    }
    solutions += ']';
    return HttpResponse::Json(200, JsonObjectWith(json::object(), "solutions", solutions));
  }

  ApiContext c_;
};

}  // namespace

void RegisterSolveRoutes(HttpServer& server, const ApiContext& context, std::size_t upload_bytes) {
  auto self = std::make_shared<SolveRoutes>(context);
  auto route = [&](const char* method, const char* pattern, const char* name, std::size_t body,
                   HttpResponse (SolveRoutes::*fn)(const HttpRequest&) const) {
    server.Route(method, pattern, RouteOptions{Role::kClient, body, name},
                 [self, fn](const HttpRequest& r) { return ((*self).*fn)(r); });
  };
  route("POST", "/v1/rigs/([^/]+)/solve", "/v1/rigs/{id}/solve",
        std::min(kSolveBodyBytes, upload_bytes), &SolveRoutes::Solve);
  route("POST", "/v1/solve", "/v1/solve", upload_bytes, &SolveRoutes::SolveInline);
  route("GET", "/v1/rigs/([^/]+)/smiles", "/v1/rigs/{id}/smiles", 0, &SolveRoutes::Smiles);
}

}  // namespace smiled::server::rig_api
