// The solving half of the rig routes (rig_solve.h).
#include "server/api/rig_solve.h"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <set>
#include <string>
#include <utility>

#include <fmt/format.h>

#include "server/api/api_util.h"
#include "server/model/model_json.h"
#include "server/rigs/solver_pool.h"
#include "smiled/scaling.h"

namespace smiled::server::rig_api {

using nlohmann::json;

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

namespace {

SolvedPoint Point(const Rig& rig, const SolverSummary& summary) {
  SolvedPoint p;
  p.weights = summary.weights.head(static_cast<Eigen::Index>(rig.blendshapes.size()));
  p.achieved = summary.achieved;
  p.achieved_right = summary.achieved_right;
  p.residual = summary.residual;
  p.reachable = summary.reachable;
  p.iterations = summary.iterations;
  p.termination = SolverTerminationName(summary.termination);
  return p;
}

}  // namespace

void CheckSideTargets(const Rig& rig, bool options_given, std::span<const SideTargets> sides,
                      Errors* errors) {
  const bool has_right = FindControlPoint(rig, kMouthCornerRight) >= 0;
  for (std::size_t i = 0; i < sides.size(); ++i) {
    if (!sides[i].right) continue;
    const std::string field = Index("targets", i) + ".right";
    if (!has_right) {
      errors->Add(field,
                  "this rig has no mouth_corner_right control point, so it has no right corner "
                  "to target");
    } else if (options_given) {
      errors->Add(field,
                  "explicit options fit the left corner only; a right-corner target needs the "
                  "default smile solve (no options)");
    }
  }
}

Parsed<std::vector<SolvedPoint>> SolveAll(const Rig& rig, const SolverOptions& options,
                                          std::span<const FeatureVector> targets,
                                          std::span<const SideTargets> sides) {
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
  auto shapes = std::make_shared<std::vector<std::string>>();
  for (const auto& [name, w] : solver->NamedWeights(summary)) shapes->push_back(name);
  std::vector<SolvedPoint> out;
  out.reserve(targets.size());
  for (std::size_t i = 0; i < targets.size(); ++i) {
    solver->Solve(targets[i], i < sides.size() ? sides[i] : SideTargets{}, &summary);
    out.push_back(Point(rig, summary));
    out.back().shapes = shapes;
  }
  return out;
}

namespace {

// The default smile solve of every target with a solver of `pool` (built for `rig`).
Parsed<std::vector<SolvedPoint>> SolveOnPool(SmileSolverPool& pool, const Rig& rig,
                                             const Eigen::Vector3d& scale,
                                             std::span<const FeatureVector> targets,
                                             std::span<const SideTargets> sides) {
  auto lease = pool.Acquire(rig, scale);
  if (!lease) return Fail(ProblemFromStatus(lease.error()));
  SmileSolverPool::Entry& e = **lease;
  SolverSummary summary = e.solver.MakeSummary();
  std::vector<SolvedPoint> out;
  out.reserve(targets.size());
  for (std::size_t i = 0; i < targets.size(); ++i) {
    const std::size_t stage =
        e.solver.Solve(targets[i], i < sides.size() ? sides[i] : SideTargets{}, &summary);
    out.push_back(Point(rig, summary));
    out.back().shapes = e.stage_shapes[stage];
    out.back().shape_set = SmileStageName(e.solver.stages()[stage].stage);
  }
  return out;
}

}  // namespace

Parsed<std::vector<SolvedPoint>> SolveDefaultSmiles(const Rig& rig, const Eigen::Vector3d& scale,
                                                    std::span<const FeatureVector> targets,
                                                    std::span<const SideTargets> sides) {
  const auto pool = std::make_shared<SmileSolverPool>();  // used once
  return SolveOnPool(*pool, rig, scale, targets, sides);
}

Parsed<std::vector<SolvedPoint>> SolveDefaultSmiles(const RegisteredRig& rig,
                                                    const Eigen::Vector3d& scale,
                                                    std::span<const FeatureVector> targets,
                                                    std::span<const SideTargets> sides) {
  if (rig.solvers == nullptr) return SolveDefaultSmiles(*rig.rig, scale, targets, sides);
  return SolveOnPool(*rig.solvers, *rig.rig, scale, targets, sides);
}

namespace {

// A number as dump() writes it: nlohmann::json's own float writer (the shortest digits that
// round-trip, by its Grisu2, formatted as its serializer does: "1.0", "1e+16"), and null for
// NaN and infinities, as its serializer writes them.
void AppendNumber(double v, std::string* out) {
  if (!std::isfinite(v)) {
    out->append("null");
    return;
  }
  // Most weights of a rig answer are exactly 0 (the shapes a stage does not move) or 1 (a
  // saturated shape): 30 of facecap's 52 per smile. These are what to_chars writes for them.
  if (v == 0.0 && !std::signbit(v)) {
    out->append("0.0");
    return;
  }
  if (v == 1.0) {
    out->append("1.0");
    return;
  }
  std::array<char, 64> buffer{};  // the serializer's own buffer size
  const char* end = nlohmann::detail::to_chars(buffer.data(), buffer.data() + buffer.size(), v);
  out->append(buffer.data(), static_cast<std::size_t>(end - buffer.data()));
}

void AppendInteger(long long v, std::string* out) {
  std::array<char, 24> buffer{};
  const char* end = std::to_chars(buffer.data(), buffer.data() + buffer.size(), v).ptr;
  out->append(buffer.data(), static_cast<std::size_t>(end - buffer.data()));
}

// `text` as dump() quotes a string: as it is, in quotes, when every byte is printable ASCII
// other than '"' and '\\' (the bytes dump() writes unchanged), else through JsonText (its
// escapes and its replacement of invalid UTF-8).
void AppendQuoted(std::string_view text, std::string* out) {
  const bool plain = std::all_of(text.begin(), text.end(), [](char c) {
    return c >= 0x20 && c <= 0x7e && c != '"' && c != '\\';
  });
  if (!plain) {
    *out += JsonText(std::string(text));
    return;
  }
  *out += '"';
  *out += text;
  *out += '"';
}

// The contract's Features object: its three members in key order, each key as dump() quotes
// it (FeaturesToJson's document, written).
void AppendFeatures(const FeatureVector& f, std::string* out) {
  static const auto kKeys = [] {
    std::array<std::pair<std::string, int>, kNumFeatures> keys;
    for (int i = 0; i < kNumFeatures; ++i) {
      std::string key;
      AppendQuoted(kFeatureNames[static_cast<std::size_t>(i)], &key);
      keys[static_cast<std::size_t>(i)] = {key + ':', i};
    }
    std::sort(keys.begin(), keys.end(), [](const auto& a, const auto& b) {
      return kFeatureNames[static_cast<std::size_t>(a.second)] <
             kFeatureNames[static_cast<std::size_t>(b.second)];
    });
    return keys;
  }();
  char sep = '{';
  for (const auto& [key, i] : kKeys) {
    *out += sep;
    *out += key;
    AppendNumber(f(i), out);
    sep = ',';
  }
  *out += '}';
}

}  // namespace

SolutionWriter::SolutionWriter(const Rig& rig) {
  // std::map's order is the names' byte order (the rig's names are distinct).
  keys_.reserve(rig.blendshapes.size());
  for (std::size_t b = 0; b < rig.blendshapes.size(); ++b) {
    std::string key;
    AppendQuoted(rig.blendshapes[b].name, &key);
    keys_.emplace_back(key + ':', static_cast<Eigen::Index>(b));
  }
  std::sort(keys_.begin(), keys_.end(), [&](const auto& a, const auto& b) {
    return rig.blendshapes[static_cast<std::size_t>(a.second)].name <
           rig.blendshapes[static_cast<std::size_t>(b.second)].name;
  });
}

const std::string& SolutionWriter::ShapesJson(
    const std::shared_ptr<const std::vector<std::string>>& shapes) {
  for (const auto& [list, text] : shapes_) {
    if (list == shapes.get()) return text;
  }
  std::string text = "[";
  for (const std::string& name : *shapes) {
    if (text.size() > 1) text += ',';
    AppendQuoted(name, &text);
  }
  text += ']';
  return shapes_.emplace_back(shapes.get(), std::move(text)).second;
}

void SolutionWriter::Append(const SolvedPoint& p, const SampleMembers* sample, std::string* out) {
  // The members in key order: achieved, achieved_right, confidence, iterations, point,
  // quality, reachable, residual, shape_set, shapes, termination, weights.
  const bool scored = sample != nullptr && sample->scored;
  *out += "{\"achieved\":";
  AppendFeatures(p.achieved, out);
  if (p.achieved_right.allFinite()) {
    *out += ",\"achieved_right\":";
    AppendFeatures(p.achieved_right, out);
  }
  if (scored) {
    *out += ",\"confidence\":";
    AppendNumber(sample->confidence, out);
  }
  *out += ",\"iterations\":";
  AppendInteger(p.iterations, out);
  if (sample != nullptr) {
    *out += ",\"point\":";
    AppendFeatures(sample->point, out);
  }
  if (scored) {
    *out += ",\"quality\":{\"mean\":";
    AppendNumber(sample->quality_mean, out);
    *out += ",\"sd\":";
    AppendNumber(sample->quality_sd, out);
    *out += '}';
  }
  *out += p.reachable ? ",\"reachable\":true" : ",\"reachable\":false";
  *out += ",\"residual\":";
  AppendNumber(p.residual, out);
  if (!p.shape_set.empty()) {
    *out += ",\"shape_set\":";
    AppendQuoted(p.shape_set, out);
  }
  if (p.shapes) {
    *out += ",\"shapes\":";
    *out += ShapesJson(p.shapes);
  }
  *out += ",\"termination\":";
  AppendQuoted(p.termination, out);
  *out += ",\"weights\":{";
  for (std::size_t k = 0; k < keys_.size(); ++k) {
    if (k > 0) *out += ',';
    *out += keys_[k].first;
    AppendNumber(p.weights(keys_[k].second), out);
  }
  *out += "}}";
}

std::string JsonObjectWith(const json& members, std::string_view key, std::string_view raw) {
  std::string out = "{";
  bool placed = false;
  auto place = [&] {
    if (out.size() > 1) out += ',';
    AppendQuoted(key, &out);
    out += ':';
    out += raw;
    placed = true;
  };
  for (auto it = members.begin(); it != members.end(); ++it) {
    if (!placed && std::string_view(it.key()) > key) place();
    if (out.size() > 1) out += ',';
    AppendQuoted(it.key(), &out);
    out += ':';
    out += JsonText(*it);
  }
  if (!placed) place();
  out += '}';
  return out;
}

}  // namespace smiled::server::rig_api
