// The rig routes (DESIGN §5, §6; proto/openapi.json): POST/GET /v1/rigs,
// GET/DELETE /v1/rigs/{id}, POST /v1/rigs/{id}/solve, POST /v1/solve (rig inline) and
// GET /v1/rigs/{id}/smiles (sample + solve: the runtime call of a game).
//
// Handlers parse and validate everything first (422 listing the bad fields), then call
// the rig cache and core's BlendshapeSolver, then serialise. The solve is deterministic
// (fixed solver seed, no state shared between requests), so the same rig, options, model
// version and seed give byte-identical answers on any thread and across restarts.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <optional>
#include <regex>
#include <set>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "server/api/api.h"
#include "server/api/api_util.h"
#include "server/api/generation.h"
#include "server/model/model_json.h"
#include "server/rigs/rig_cache.h"
#include "smiled/rig.h"
#include "smiled/rig_io.h"
#include "smiled/scaling.h"
#include "smiled/solver.h"

namespace smiled::server {
namespace {

using nlohmann::json;

// Limits of the contract (proto/openapi.json).
constexpr std::size_t kSolveBodyBytes = std::size_t{1} << 20;
constexpr std::size_t kMaxTargets = 1000;
constexpr int kDefaultMaxIterations = 50;
constexpr int kMaxIterations = 1000;
constexpr double kDefaultRegularization = 0.001;
constexpr double kMaxRegularization = 1e6;
constexpr double kMaxFeatureWeight = 1e6;
constexpr std::size_t kMaxRigNameLength = 128;
constexpr std::size_t kMaxBlendshapeNameLength = 128;
constexpr std::size_t kMaxCompactBlendshapes = 1024;
constexpr std::size_t kMaxListedErrors = 100;

// ---- errors ---------------------------------------------------------------------------

// The field errors of one request, all reported at once (capped).
class Errors {
 public:
  void Add(std::string path, std::string message) {
    if (list_.size() < kMaxListedErrors) list_.push_back({std::move(path), std::move(message)});
    ++count_;
  }
  void Add(const Status& s) { Add(s.field(), s.message()); }
  bool empty() const { return count_ == 0; }
  HttpResponse Reply(std::string_view what) const {
    std::string detail =
        count_ == 1 ? fmt::format("invalid {}: {} {}", what, list_[0].path, list_[0].message)
                    : fmt::format("{} invalid fields in the {}", count_, what);
    return ValidationProblem(std::move(detail), list_);
  }

 private:
  std::vector<FieldError> list_;
  std::size_t count_ = 0;
};

HttpResponse RigNotFound(const std::string& id) {
  return Problem(404, "Not Found", fmt::format("no rig '{}'", id), {{"path.id", "no such rig"}});
}

bool ValidRigId(const std::string& id) {
  if (id.empty() || id.size() > 64) return false;
  return std::all_of(id.begin(), id.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
           c == '-';
  });
}

std::string MediaType(const HttpRequest& req) {
  std::string type = req.Header("content-type").value_or("");
  type = type.substr(0, type.find(';'));
  while (!type.empty() && (type.back() == ' ' || type.back() == '\t')) type.pop_back();
  std::transform(type.begin(), type.end(), type.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return type;
}

bool IsJsonMedia(const std::string& media) {
  return media == "application/json" ||
         (media.size() > 5 && media.compare(media.size() - 5, 5, "+json") == 0);
}

// ---- JSON <-> rig -----------------------------------------------------------------------

json Vec3Json(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

json RigJson(const RegisteredRig& r) {
  const Rig& rig = *r.rig;
  json shapes = json::array();
  json sources = json::object();
  for (const Blendshape& b : rig.blendshapes) {
    shapes.push_back(b.name);
    if (!b.source_name.empty() && b.source_name != b.name) sources[b.name] = b.source_name;
  }
  return {{"id", r.id},
          {"name", r.name},
          {"format", r.format},
          {"created_at", r.created_at},
          {"blendshapes", std::move(shapes)},
          {"source_names", std::move(sources)},
          {"neutral", FeaturesToJson(r.neutral.data())},
          {"up", Vec3Json(RigUpAxis(rig))},
          {"control_points", rig.points}};
}

// The schema rules of CompactRig that core's parser does not enforce (unknown fields,
// name lengths, item counts); core checks the geometry and the references.
void CheckCompactRigShape(const json& j, const std::string& prefix, Errors* errors) {
  if (Status s =
          CheckFields(j, prefix,
                      {"name", "units", "frame", "source", "description", "control_point_note",
                       "up", "control_points", "blendshapes", "correctives"});
      !s.ok()) {
    errors->Add(s);
  }
  if (auto it = j.find("name"); it != j.end()) {
    if (!it->is_string() || it->get_ref<const std::string&>().empty() ||
        it->get_ref<const std::string&>().size() > kMaxRigNameLength) {
      errors->Add(Join(prefix, "name"),
                  fmt::format("must be a string of 1..{} characters", kMaxRigNameLength));
    }
  }
  auto shapes = j.find("blendshapes");
  if (shapes == j.end()) {
    errors->Add(Join(prefix, "blendshapes"), "is required");
  } else if (!shapes->is_array() || shapes->empty() || shapes->size() > kMaxCompactBlendshapes) {
    errors->Add(Join(prefix, "blendshapes"),
                fmt::format("must be an array of 1..{} blendshapes", kMaxCompactBlendshapes));
  } else {
    for (std::size_t i = 0; i < shapes->size(); ++i) {
      const json& b = (*shapes)[i];
      if (!b.is_object()) continue;  // core names it
      const std::string field = Index(Join(prefix, "blendshapes"), i);
      if (Status s = CheckFields(b, field, {"name", "source_name", "deltas"}); !s.ok()) {
        errors->Add(s);
      }
      if (auto n = b.find("name");
          n != b.end() && n->is_string() &&
          n->get_ref<const std::string&>().size() > kMaxBlendshapeNameLength) {
        errors->Add(Join(field, "name"),
                    fmt::format("must be at most {} characters", kMaxBlendshapeNameLength));
      }
    }
  }
  if (auto correctives = j.find("correctives"); correctives != j.end() && correctives->is_array()) {
    for (std::size_t i = 0; i < correctives->size(); ++i) {
      const json& c = (*correctives)[i];
      if (!c.is_object()) continue;
      if (Status s =
              CheckFields(c, Index(Join(prefix, "correctives"), i), {"name", "shapes", "deltas"});
          !s.ok()) {
        errors->Add(s);
      }
    }
  }
}

// A compact rig object (the body of POST /v1/rigs, or "rig" of POST /v1/solve).
Parsed<Rig> ParseRigObject(const json& j, const std::string& prefix, std::string_view what) {
  Errors errors;
  if (!j.is_object()) {
    errors.Add(prefix, "must be an object (a compact rig)");
    return Fail(errors.Reply(what));
  }
  CheckCompactRigShape(j, prefix, &errors);
  if (!errors.empty()) return Fail(errors.Reply(what));
  Result<Rig> rig = ParseCompactRig(j.dump());
  if (!rig) {
    Status s = prefix.empty() ? rig.error() : rig.error().WithFieldPrefix(prefix);
    errors.Add(s.field(), s.message());
    return Fail(errors.Reply(what));
  }
  if (rig->name.empty()) rig->name = "rig";
  return std::move(*rig);
}

// ---- solve options ----------------------------------------------------------------------

// A name as the request gave it, and where.
struct NamedField {
  std::string name;
  std::string field;
};

// The solve options of a request, before they are checked against a rig.
struct SolveOptionsInput {
  std::optional<std::vector<NamedField>> blendshapes;
  std::vector<std::array<NamedField, 2>> symmetric;
  double regularization = kDefaultRegularization;
  std::vector<std::pair<NamedField, double>> w0;
  Eigen::Vector3d feature_weights = Eigen::Vector3d::Ones();
  int max_iterations = kDefaultMaxIterations;
};

bool IsInteger(const json& v) { return v.is_number_integer() || v.is_number_unsigned(); }

// A number in [lo, hi] (or an error added).
std::optional<double> NumberIn(const json& v, const std::string& field, double lo, double hi,
                               Errors* errors) {
  if (!v.is_number() || !std::isfinite(v.get<double>()) || v.get<double>() < lo ||
      v.get<double>() > hi) {
    errors->Add(field, fmt::format("must be a number in [{}, {}]", lo, hi));
    return std::nullopt;
  }
  return v.get<double>();
}

std::optional<NamedField> NameAt(const json& v, const std::string& field, Errors* errors) {
  if (!v.is_string() || v.get_ref<const std::string&>().empty() ||
      v.get_ref<const std::string&>().size() > kMaxBlendshapeNameLength) {
    errors->Add(field, fmt::format("must be a blendshape name (a string of 1..{} characters)",
                                   kMaxBlendshapeNameLength));
    return std::nullopt;
  }
  return NamedField{v.get<std::string>(), field};
}

SolveOptionsInput ParseOptionsJson(const json& o, const std::string& prefix, Errors* errors) {
  SolveOptionsInput in;
  if (!o.is_object()) {
    errors->Add(prefix, "must be an object");
    return in;
  }
  if (Status s = CheckFields(o, prefix,
                             {"blendshapes", "symmetric", "regularization", "w0", "feature_weights",
                              "max_iterations"});
      !s.ok()) {
    errors->Add(s);
  }
  if (auto it = o.find("blendshapes"); it != o.end()) {
    const std::string field = Join(prefix, "blendshapes");
    if (!it->is_array() || it->empty()) {
      errors->Add(field, "must be a non-empty array of blendshape names");
    } else {
      in.blendshapes.emplace();
      for (std::size_t i = 0; i < it->size(); ++i) {
        if (auto n = NameAt((*it)[i], Index(field, i), errors)) in.blendshapes->push_back(*n);
      }
    }
  }
  if (auto it = o.find("symmetric"); it != o.end()) {
    const std::string field = Join(prefix, "symmetric");
    if (!it->is_array()) {
      errors->Add(field, "must be an array of name pairs");
    } else {
      for (std::size_t i = 0; i < it->size(); ++i) {
        const json& pair = (*it)[i];
        const std::string pf = Index(field, i);
        if (!pair.is_array() || pair.size() != 2) {
          errors->Add(pf, "must be a pair [a, b] of blendshape names");
          continue;
        }
        auto a = NameAt(pair[0], Index(pf, 0), errors);
        auto b = NameAt(pair[1], Index(pf, 1), errors);
        if (a && b) in.symmetric.push_back({*a, *b});
      }
    }
  }
  if (auto it = o.find("regularization"); it != o.end()) {
    if (auto v = NumberIn(*it, Join(prefix, "regularization"), 0.0, kMaxRegularization, errors)) {
      in.regularization = *v;
    }
  }
  if (auto it = o.find("w0"); it != o.end()) {
    const std::string field = Join(prefix, "w0");
    if (!it->is_object()) {
      errors->Add(field, "must be an object of blendshape name -> weight");
    } else {
      for (auto w = it->begin(); w != it->end(); ++w) {
        const std::string wf = Join(field, w.key());
        if (auto v = NumberIn(w.value(), wf, 0.0, 1.0, errors)) {
          in.w0.push_back({NamedField{w.key(), wf}, *v});
        }
      }
    }
  }
  if (auto it = o.find("feature_weights"); it != o.end()) {
    const std::string field = Join(prefix, "feature_weights");
    if (!it->is_object()) {
      errors->Add(field, "must be an object of feature -> weight");
    } else {
      if (Status s =
              CheckFields(*it, field, {kFeatureNames[0], kFeatureNames[1], kFeatureNames[2]});
          !s.ok()) {
        errors->Add(s);
      }
      for (int i = 0; i < kNumFeatures; ++i) {
        if (auto f = it->find(kFeatureNames[static_cast<std::size_t>(i)]); f != it->end()) {
          if (auto v = NumberIn(*f, Join(field, kFeatureNames[static_cast<std::size_t>(i)]), 0.0,
                                kMaxFeatureWeight, errors)) {
            in.feature_weights(i) = *v;
          }
        }
      }
      if (in.feature_weights.maxCoeff() <= 0.0) {
        errors->Add(field, "at least one feature weight must be positive");
      }
    }
  }
  if (auto it = o.find("max_iterations"); it != o.end()) {
    const std::string field = Join(prefix, "max_iterations");
    if (!IsInteger(*it) || it->get<double>() < 1 || it->get<double>() > kMaxIterations) {
      errors->Add(field, fmt::format("must be an integer in [1, {}]", kMaxIterations));
    } else {
      in.max_iterations = static_cast<int>(it->get<std::int64_t>());
    }
  }
  return in;
}

// Comma-separated names of a query parameter ("a,b,c").
std::vector<std::string> SplitList(const std::string& text, char sep) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t end = text.find(sep, start);
    out.push_back(text.substr(start, end == std::string::npos ? std::string::npos : end - start));
    if (end == std::string::npos) break;
    start = end + 1;
  }
  return out;
}

// regularization, max_iterations, blendshapes, symmetric of GET /v1/rigs/{id}/smiles.
SolveOptionsInput ParseOptionsQuery(const HttpRequest& req, Errors* errors) {
  SolveOptionsInput in;
  if (auto v = QueryDouble(req, "regularization", 0.0, kMaxRegularization); !v) {
    errors->Add(v.error());
  } else if (*v) {
    in.regularization = **v;
  }
  if (auto v = QueryInt(req, "max_iterations", 1, kMaxIterations); !v) {
    errors->Add(v.error());
  } else if (*v) {
    in.max_iterations = static_cast<int>(**v);
  }
  if (auto text = req.Query("blendshapes")) {
    in.blendshapes.emplace();
    for (const std::string& name : SplitList(*text, ',')) {
      if (name.empty() || name.size() > kMaxBlendshapeNameLength) {
        errors->Add("query.blendshapes", "must be a comma-separated list of blendshape names");
        break;
      }
      in.blendshapes->push_back({name, "query.blendshapes"});
    }
  }
  if (auto text = req.Query("symmetric")) {
    for (const std::string& pair : SplitList(*text, ',')) {
      const std::vector<std::string> ab = SplitList(pair, '~');
      if (ab.size() != 2 || ab[0].empty() || ab[1].empty() ||
          ab[0].size() > kMaxBlendshapeNameLength || ab[1].size() > kMaxBlendshapeNameLength) {
        errors->Add("query.symmetric", "must be comma-separated pairs a~b of blendshape names");
        break;
      }
      in.symmetric.push_back(
          {NamedField{ab[0], "query.symmetric"}, NamedField{ab[1], "query.symmetric"}});
    }
  }
  return in;
}

// The default S of DESIGN §5: the current model's scaled space (divisor per feature), else
// the ranges of the default sweep.
Eigen::Vector3d FeatureScale(const Model* model) {
  Eigen::Vector3d scale = kDefaultFeatureScale;
  if (model == nullptr || model->scaling().dim() != kNumFeatures) return scale;
  for (int i = 0; i < kNumFeatures; ++i) {
    const double d = model->scaling().divisor(i);
    if (std::isfinite(d) && d > 0.0) scale(i) = d;
  }
  return scale;
}

// Checks the names against the rig and builds core's options.
SolverOptions ResolveOptions(const SolveOptionsInput& in, const Rig& rig,
                             const Eigen::Vector3d& scale, Errors* errors) {
  SolverOptions o;
  o.regularization = in.regularization;
  o.max_iterations = in.max_iterations;
  o.feature_scale = scale;
  o.feature_weights = in.feature_weights;
  auto known = [&](const NamedField& n, std::string_view what) {
    if (FindBlendshape(rig, n.name) >= 0) return true;
    errors->Add(n.field, fmt::format("{}'{}' is not a blendshape of this rig", what, n.name));
    return false;
  };
  std::set<std::string> subset;
  if (in.blendshapes) {
    for (const NamedField& n : *in.blendshapes) {
      if (!known(n, "")) continue;
      if (!subset.insert(n.name).second) {
        errors->Add(n.field, fmt::format("'{}' is listed twice", n.name));
        continue;
      }
      o.blendshapes.push_back(n.name);
    }
  }
  auto in_subset = [&](const NamedField& n, std::string_view where) {
    if (!in.blendshapes || subset.count(n.name) != 0) return true;
    errors->Add(n.field, fmt::format("'{}' must also be listed in {}", n.name, where));
    return false;
  };
  const std::string subset_field =
      in.blendshapes && !in.blendshapes->empty()
          ? in.blendshapes->front().field.substr(0, in.blendshapes->front().field.find('['))
          : std::string("blendshapes");
  std::set<std::string> tied;
  for (const auto& [a, b] : in.symmetric) {
    const bool ok_a = known(a, "") && in_subset(a, subset_field);
    const bool ok_b = known(b, "") && in_subset(b, subset_field);
    if (!ok_a || !ok_b) continue;
    if (a.name == b.name) {
      errors->Add(b.field, "a pair needs two different blendshapes");
      continue;
    }
    bool twice = false;
    for (const NamedField* n : {&a, &b}) {
      if (!tied.insert(n->name).second) {
        errors->Add(n->field, fmt::format("'{}' is in more than one pair", n->name));
        twice = true;
      }
    }
    if (!twice) o.symmetric.emplace_back(a.name, b.name);
  }
  for (const auto& [n, value] : in.w0) {
    if (!known(n, "") || !in_subset(n, subset_field)) continue;
    o.rest_weights.emplace_back(n.name, value);
  }
  return o;
}

// The default solve set of GET /v1/rigs/{id}/smiles: the rig's ARKit mouth shapes, which
// make symmetric-looking smiles and solve ~3x faster than all 52 ARKit shapes (measured on
// facecap: p50 0.8 ms vs 2.2 ms for count=10); a rig with none of them uses every shape
// that moves a control point the features read, and failing that every shape.
constexpr std::array<std::string_view, 12> kMouthShapes = {
    "jawOpen",           "mouthSmileLeft",     "mouthSmileRight",     "mouthFrownLeft",
    "mouthFrownRight",   "mouthStretchLeft",   "mouthStretchRight",   "mouthUpperUpLeft",
    "mouthUpperUpRight", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthPucker"};

std::vector<NamedField> DefaultSmileShapes(const Rig& rig) {
  std::vector<NamedField> out;
  for (std::string_view name : kMouthShapes) {
    if (FindBlendshape(rig, name) >= 0) out.push_back({std::string(name), "query.blendshapes"});
  }
  if (!out.empty()) return out;
  std::vector<int> feature_points;
  for (std::string_view p : kRequiredPoints) feature_points.push_back(FindControlPoint(rig, p));
  for (const Blendshape& b : rig.blendshapes) {
    bool moves = false;
    for (int p : feature_points) moves = moves || (p >= 0 && !b.deltas.col(p).isZero(0.0));
    if (moves) out.push_back({b.name, "query.blendshapes"});
  }
  if (out.empty()) {
    for (const Blendshape& b : rig.blendshapes) out.push_back({b.name, "query.blendshapes"});
  }
  return out;
}

// ---- targets and solutions ------------------------------------------------------------

std::vector<FeatureVector> ParseTargets(const json& body, Errors* errors) {
  std::vector<FeatureVector> targets;
  auto it = body.find("targets");
  if (it == body.end()) {
    errors->Add("targets", "is required");
    return targets;
  }
  if (!it->is_array() || it->empty() || it->size() > kMaxTargets) {
    errors->Add("targets", fmt::format("must be an array of 1..{} points", kMaxTargets));
    return targets;
  }
  targets.reserve(it->size());
  for (std::size_t i = 0; i < it->size(); ++i) {
    const std::string field = Index("targets", i);
    double f[3] = {0, 0, 0};
    if (Status s = FeaturesFromJson((*it)[i], field, f); !s.ok()) {
      errors->Add(s);
      continue;
    }
    bool ok = true;
    if (f[kLipCornerAngle] < -180.0 || f[kLipCornerAngle] > 180.0) {
      errors->Add(Join(field, kFeatureNames[0]), "must be in [-180, 180] degrees");
      ok = false;
    }
    for (int k : {kLipCornerExtension, kDentalShow}) {
      if (f[k] < 0.0) {
        errors->Add(Join(field, kFeatureNames[static_cast<std::size_t>(k)]), "must be >= 0");
        ok = false;
      }
    }
    if (ok) targets.emplace_back(f[0], f[1], f[2]);
  }
  return targets;
}

// Solutions in the contract's shape (weights over every blendshape of the rig).
struct SolvedPoint {
  json weights;
  FeatureVector achieved;
  double residual = 0.0;
  bool reachable = false;
  int iterations = 0;
  std::string_view termination;
};

Parsed<std::vector<SolvedPoint>> SolveAll(const Rig& rig, const SolverOptions& options,
                                          std::span<const FeatureVector> targets) {
  Result<BlendshapeSolver> solver = BlendshapeSolver::Create(rig, options);
  if (!solver) {
    // The names were checked already; what is left is an option core refuses.
    const Status& s = solver.error();
    if (s.code() == StatusCode::kInvalidArgument || s.code() == StatusCode::kNotFound) {
      return Fail(
          ValidationProblem("invalid solve options: " + s.message(), {{s.field(), s.message()}}));
    }
    return Fail(ProblemFromStatus(s));
  }
  SolverSummary summary = solver->MakeSummary();
  std::vector<SolvedPoint> out;
  out.reserve(targets.size());
  for (const FeatureVector& t : targets) {
    solver->Solve(t, &summary);
    SolvedPoint p;
    p.weights = json::object();
    for (std::size_t b = 0; b < rig.blendshapes.size(); ++b) {
      p.weights[rig.blendshapes[b].name] = summary.weights(static_cast<Eigen::Index>(b));
    }
    p.achieved = summary.achieved;
    p.residual = summary.residual;
    p.reachable = summary.reachable;
    p.iterations = summary.iterations;
    p.termination = SolverTerminationName(summary.termination);
    out.push_back(std::move(p));
  }
  return out;
}

json SolutionJson(SolvedPoint&& p) {
  return {{"weights", std::move(p.weights)}, {"achieved", FeaturesToJson(p.achieved.data())},
          {"residual", p.residual},          {"reachable", p.reachable},
          {"iterations", p.iterations},      {"termination", std::string(p.termination)}};
}

// ---- GLB uploads ------------------------------------------------------------------------

// What the GLB's JSON chunk says about defaults: the first mesh with morph targets and a
// name (scene, else that mesh). Best effort: a broken file is left to the loader.
struct GlbDefaults {
  int mesh = 0;
  std::string name;
};

GlbDefaults PeekGlb(std::string_view glb, std::optional<int> mesh) {
  GlbDefaults d;
  auto u32 = [&](std::size_t at) {
    std::uint32_t v = 0;
    std::memcpy(&v, glb.data() + at, sizeof(v));
    return v;  // GLB is little-endian, as is every platform smiled builds for
  };
  if (glb.size() < 20 || glb.substr(0, 4) != "glTF") return d;
  const std::uint32_t length = u32(12);
  if (u32(16) != 0x4E4F534Au || length > glb.size() - 20) return d;
  const json doc = json::parse(glb.substr(20, length), nullptr, /*allow_exceptions=*/false);
  if (!doc.is_object()) return d;
  const auto meshes = doc.find("meshes");
  if (mesh) {
    d.mesh = *mesh;
  } else if (meshes != doc.end() && meshes->is_array()) {
    for (std::size_t i = 0; i < meshes->size(); ++i) {
      const json& m = (*meshes)[i];
      const auto prims = m.is_object() ? m.find("primitives") : m.end();
      if (!m.is_object() || prims == m.end() || !prims->is_array() || prims->empty()) continue;
      const json& p0 = (*prims)[0];
      const auto targets = p0.is_object() ? p0.find("targets") : p0.end();
      if (p0.is_object() && targets != p0.end() && targets->is_array() && !targets->empty()) {
        d.mesh = static_cast<int>(i);
        break;
      }
    }
  }
  auto name_of = [](const json& o) -> std::string {
    if (!o.is_object()) return {};
    auto n = o.find("name");
    if (n == o.end() || !n->is_string()) return {};
    return n->get<std::string>().substr(0, kMaxRigNameLength);
  };
  if (auto scenes = doc.find("scenes"); scenes != doc.end() && scenes->is_array()) {
    std::size_t scene = 0;
    if (auto s = doc.find("scene"); s != doc.end() && s->is_number_unsigned()) {
      scene = s->get<std::size_t>();
    }
    if (scene < scenes->size()) d.name = name_of((*scenes)[scene]);
  }
  if (d.name.empty() && meshes != doc.end() && meshes->is_array() && d.mesh >= 0 &&
      static_cast<std::size_t>(d.mesh) < meshes->size()) {
    d.name = name_of((*meshes)[static_cast<std::size_t>(d.mesh)]);
  }
  return d;
}

constexpr std::array<std::string_view, 6> kLandmarkParams = {
    "upper_lip",          "lower_lip",  "mouth_corner_left",
    "mouth_corner_right", "pupil_left", "pupil_right"};

// ---- the routes -----------------------------------------------------------------------

class RigRoutes {
 public:
  explicit RigRoutes(const ApiContext& c) : c_(c) {}

  HttpResponse Create(const HttpRequest& req) const {
    const std::string media = MediaType(req);
    if (media == "model/gltf-binary") return CreateFromGlb(req);
    if (!IsJsonMedia(media)) {
      return Problem(415, "Unsupported Media Type",
                     "the body must be application/json (a compact rig) or model/gltf-binary "
                     "(Content-Type was '" +
                         req.Header("content-type").value_or("") + "')",
                     {{"header.content-type", "must be application/json or model/gltf-binary"}});
    }
    if (!req.query.empty()) {
      const std::string name = req.query.begin()->first;
      return ValidationProblem(
          "query parameters apply to model/gltf-binary uploads only",
          {{"query." + name, "is not a parameter of a compact JSON (application/json) upload"}});
    }
    auto body = ParseJsonObject(req);
    if (!body) return body.error();
    auto rig = ParseRigObject(*body, "", "rig");
    if (!rig) return rig.error();
    return Register(*rig, "json");
  }

  HttpResponse List(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    auto rigs = c_.rigs->List();
    if (!rigs) return ProblemFromStatus(rigs.error());
    json list = json::array();
    for (const auto& r : *rigs) {
      list.push_back({{"id", r->id},
                      {"name", r->name},
                      {"format", r->format},
                      {"created_at", r->created_at},
                      {"blendshape_count", r->rig->blendshapes.size()}});
    }
    return JsonReply(200, {{"rigs", std::move(list)}});
  }

  HttpResponse Get(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    auto rig = Lookup(req);
    if (!rig) return rig.error();
    return JsonReply(200, RigJson(**rig));
  }

  HttpResponse Delete(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    const std::string& id = req.path_params.at(0);
    if (!ValidRigId(id)) return RigNotFound(id);
    if (Status s = c_.rigs->Delete(id); !s.ok()) {
      if (s.code() == StatusCode::kNotFound) return RigNotFound(id);
      return ProblemFromStatus(s);
    }
    HttpResponse r;
    r.status = 204;
    r.content_type.clear();
    return r;
  }

  HttpResponse Solve(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {}); !s.ok()) return ProblemFromStatus(s);
    auto rig = Lookup(req);
    if (!rig) return rig.error();
    auto body = ParseJsonObject(req);
    if (!body) return body.error();
    Errors errors;
    if (Status s = CheckFields(*body, "", {"targets", "options"}); !s.ok()) errors.Add(s);
    return SolveBody(*(*rig)->rig, *body, &errors);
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
    return SolveBody(*rig, *body, &errors);
  }

  HttpResponse Smiles(const HttpRequest& req) const {
    if (Status s =
            CheckQuery(req, {"level", "count", "seed", "m", "r", "n", "t", "model_version",
                             "regularization", "max_iterations", "blendshapes", "symmetric"});
        !s.ok()) {
      return ProblemFromStatus(s);
    }
    auto rig = Lookup(req);
    if (!rig) return rig.error();
    Errors errors;
    SolveOptionsInput input = ParseOptionsQuery(req, &errors);
    if (!errors.empty()) return errors.Reply("query");
    auto generated = GenerateSmiles(req, c_);
    if (!generated) return generated.error();
    const Rig& r = *(*rig)->rig;
    if (!input.blendshapes) {
      // The default set, plus the shapes of any tied pair the client named.
      input.blendshapes = DefaultSmileShapes(r);
      for (const auto& pair : input.symmetric) {
        for (const NamedField& n : pair) {
          const bool listed = std::any_of(input.blendshapes->begin(), input.blendshapes->end(),
                                          [&](const NamedField& b) { return b.name == n.name; });
          if (!listed) input.blendshapes->push_back(n);
        }
      }
    }
    SolverOptions options = ResolveOptions(input, r, FeatureScale(generated->model.get()), &errors);
    if (!errors.empty()) return errors.Reply("query");
    const SmilesResult& s = generated->result;
    std::vector<FeatureVector> targets;
    targets.reserve(s.points.size());
    for (const auto& p : s.points) targets.emplace_back(p[0], p[1], p[2]);
    auto solved = SolveAll(r, options, targets);
    if (!solved) return solved.error();
    json smiles = json::array();
    for (std::size_t i = 0; i < targets.size(); ++i) {
      json one = SolutionJson(std::move((*solved)[i]));
      one["point"] = FeaturesToJson(targets[i].data());
      smiles.push_back(std::move(one));
    }
    return JsonReply(200, {{"model_version", generated->model->version()},
                           {"level", s.label},
                           {"seed", s.seed},
                           {"rig", (*rig)->id},
                           {"params", ParamsJson(s.params, s.m_auto)},
                           {"acceptance_rate", s.acceptance_rate},
                           {"smiles", std::move(smiles)}});
  }

  static void Register(HttpServer& server, const std::shared_ptr<RigRoutes>& self,
                       std::size_t upload_bytes) {
    auto route = [&](const char* method, const char* pattern, const char* name, Role role,
                     std::size_t body, HttpResponse (RigRoutes::*fn)(const HttpRequest&) const) {
      server.Route(method, pattern, RouteOptions{role, body, name},
                   [self, fn](const HttpRequest& r) { return ((*self).*fn)(r); });
    };
    route("POST", "/v1/rigs", "/v1/rigs", Role::kAdmin, upload_bytes, &RigRoutes::Create);
    route("GET", "/v1/rigs", "/v1/rigs", Role::kClient, 0, &RigRoutes::List);
    route("GET", "/v1/rigs/([^/]+)", "/v1/rigs/{id}", Role::kClient, 0, &RigRoutes::Get);
    route("DELETE", "/v1/rigs/([^/]+)", "/v1/rigs/{id}", Role::kAdmin, 0, &RigRoutes::Delete);
    route("POST", "/v1/rigs/([^/]+)/solve", "/v1/rigs/{id}/solve", Role::kClient,
          std::min(kSolveBodyBytes, upload_bytes), &RigRoutes::Solve);
    route("POST", "/v1/solve", "/v1/solve", Role::kClient, upload_bytes, &RigRoutes::SolveInline);
    route("GET", "/v1/rigs/([^/]+)/smiles", "/v1/rigs/{id}/smiles", Role::kClient, 0,
          &RigRoutes::Smiles);
  }

 private:
  Parsed<std::shared_ptr<const RegisteredRig>> Lookup(const HttpRequest& req) const {
    const std::string& id = req.path_params.at(0);
    if (!ValidRigId(id)) return Fail(RigNotFound(id));
    auto rig = c_.rigs->Get(id);
    if (!rig) {
      if (rig.error().code() == StatusCode::kNotFound) return Fail(RigNotFound(id));
      return Fail(ProblemFromStatus(rig.error()));
    }
    return *rig;
  }

  HttpResponse SolveBody(const Rig& rig, const json& body, Errors* errors) const {
    std::vector<FeatureVector> targets = ParseTargets(body, errors);
    SolveOptionsInput input;
    if (auto it = body.find("options"); it != body.end()) {
      input = ParseOptionsJson(*it, "options", errors);
    }
    if (!errors->empty()) return errors->Reply("request");
    const std::shared_ptr<const Model> model = c_.models ? c_.models->Current() : nullptr;
    SolverOptions options = ResolveOptions(input, rig, FeatureScale(model.get()), errors);
    if (!errors->empty()) return errors->Reply("request");
    auto solved = SolveAll(rig, options, targets);
    if (!solved) return solved.error();
    json solutions = json::array();
    for (SolvedPoint& p : *solved) solutions.push_back(SolutionJson(std::move(p)));
    return JsonReply(200, {{"solutions", std::move(solutions)}});
  }

  HttpResponse Register(const Rig& rig, std::string_view format) const {
    auto registered = c_.rigs->Register(rig, format);
    if (!registered) {
      const Status& s = registered.error();
      if (s.code() == StatusCode::kInvalidArgument) {
        return ValidationProblem("invalid rig: " + s.message(), {{s.field(), s.message()}});
      }
      return ProblemFromStatus(s);
    }
    HttpResponse r = JsonReply(registered->created ? 201 : 200, RigJson(*registered->rig));
    if (registered->created) r.headers.emplace_back("Location", "/v1/rigs/" + registered->rig->id);
    return r;
  }

  HttpResponse CreateFromGlb(const HttpRequest& req) const {
    if (Status s = CheckQuery(req, {"name", "mesh", "upper_lip", "lower_lip", "mouth_corner_left",
                                    "mouth_corner_right", "pupil_left", "pupil_right", "up"});
        !s.ok()) {
      return ProblemFromStatus(s);
    }
    Errors errors;
    GltfRigSpec spec;
    std::optional<int> mesh;
    if (auto m = QueryInt(req, "mesh", 0, std::numeric_limits<std::int32_t>::max()); !m) {
      errors.Add(m.error());
    } else if (*m) {
      mesh = static_cast<int>(**m);
    }
    std::optional<std::string> name;
    if (auto n = QueryString(req, "name", kMaxRigNameLength); !n) {
      errors.Add(n.error());
    } else if (*n) {
      if ((*n)->empty()) {
        errors.Add("query.name", "must not be empty");
      } else {
        name = **n;
      }
    }
    LandmarkRef* slots[] = {&spec.upper_lip, &spec.lower_lip,  &spec.mouth_corner_left,
                            nullptr,         &spec.pupil_left, &spec.pupil_right};
    for (std::size_t i = 0; i < kLandmarkParams.size(); ++i) {
      const std::string param(kLandmarkParams[i]);
      const std::string field = "query." + param;
      auto text = QueryString(req, param, 256);
      if (!text) {
        errors.Add(text.error());
        continue;
      }
      if (!*text) {
        if (slots[i] != nullptr) errors.Add(field, "is required for a model/gltf-binary upload");
        continue;
      }
      auto ref = ParseLandmarkRef(**text);
      if (!ref) {
        errors.Add(field, ref.error().message());
        continue;
      }
      if (slots[i] != nullptr) {
        *slots[i] = *ref;
      } else {
        spec.mouth_corner_right = *ref;
      }
    }
    std::optional<Eigen::Vector3d> up;
    if (auto text = req.Query("up")) {
      auto ref = ParseLandmarkRef(*text);
      if (!ref || ref->kind != LandmarkRef::Kind::kPoint || ref->point.norm() == 0.0) {
        errors.Add("query.up", "must be a non-zero direction x,y,z");
      } else {
        up = ref->point;
      }
    }
    if (!errors.empty()) return errors.Reply("upload");

    const GlbDefaults defaults = PeekGlb(req.body, mesh);
    spec.mesh = defaults.mesh;
    spec.name = name.value_or(defaults.name.empty() ? "rig" : defaults.name);
    const std::span<const std::uint8_t> bytes(
        reinterpret_cast<const std::uint8_t*>(req.body.data()), req.body.size());
    Result<Rig> rig = LoadGltfRig(bytes, spec);
    if (!rig) {
      const Status& s = rig.error();
      if (s.code() == StatusCode::kInternal) return ProblemFromStatus(s);
      std::string field = s.field();
      if (field.starts_with("landmarks.")) field = "query." + field.substr(10);
      if (field == "mesh") field = "query.mesh";
      const char* what = s.code() == StatusCode::kDataLoss        ? "truncated or corrupt glTF"
                         : s.code() == StatusCode::kUnimplemented ? "unsupported glTF"
                                                                  : "invalid glTF rig";
      return ValidationProblem(fmt::format("{}: {}", what, s.message()), {{field, s.message()}});
    }
    if (rig->blendshapes.empty()) {
      return ValidationProblem(fmt::format("mesh {} has no morph targets", spec.mesh),
                               {{"query.mesh", "the mesh has no morph targets (blendshapes)"}});
    }
    if (up) rig->up = *up;
    rig->name = spec.name;
    return Register(*rig, "glb");
  }

  ApiContext c_;
};

}  // namespace

void RegisterRigRoutes(HttpServer& server, const ApiContext& context) {
  const std::size_t upload = context.config != nullptr && context.config->max_body_bytes > 0
                                 ? static_cast<std::size_t>(context.config->max_body_bytes)
                                 : std::size_t{8} << 20;
  RigRoutes::Register(server, std::make_shared<RigRoutes>(context), upload);
}

}  // namespace smiled::server
