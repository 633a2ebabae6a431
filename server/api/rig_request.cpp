// Parsing the requests of the rig routes (rig_request.h).
#include "server/api/rig_request.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>

#include <fmt/format.h>

#include "server/model/model_json.h"

namespace smiled::server::rig_api {

using nlohmann::json;

CompactRigOptions ContractCompactRigOptions() {
  CompactRigOptions o;
  o.reject_unknown_fields = true;
  o.min_name_length = 1;
  o.max_name_length = kMaxRigNameLength;
  o.max_blendshape_name_length = kMaxBlendshapeNameLength;
  o.min_blendshapes = 1;
  o.max_blendshapes = kMaxCompactBlendshapes;
  return o;
}

void Errors::Add(std::string path, std::string message) {
  if (list_.size() < kMaxListedErrors) list_.push_back({std::move(path), std::move(message)});
  ++count_;
}

HttpResponse Errors::Reply(std::string_view what) const {
  std::string detail = count_ == 1
                           ? fmt::format("invalid {}: {} {}", what, list_[0].path, list_[0].message)
                           : fmt::format("{} invalid fields in the {}", count_, what);
  return ValidationProblem(std::move(detail), list_);
}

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

Parsed<std::shared_ptr<const RegisteredRig>> LookupRig(RigCache& rigs, const HttpRequest& req) {
  const std::string& id = req.path_params.at(0);
  if (!ValidRigId(id)) return Fail(RigNotFound(id));
  auto rig = rigs.Get(id);
  if (!rig) {
    if (rig.error().code() == StatusCode::kNotFound) return Fail(RigNotFound(id));
    // A replica refused what its primary sent (content that does not hash to the id).
    if (rigs.remote() && rig.error().code() == StatusCode::kDataLoss) {
      return Fail(Problem(502, "Bad Gateway", rig.error().message()));
    }
    return Fail(ProblemFromStatus(rig.error()));
  }
  return *rig;
}

// ---- JSON <-> rig -----------------------------------------------------------------------

static json Vec3Json(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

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

Parsed<Rig> ParseRigObject(const json& j, const std::string& prefix, std::string_view what) {
  Errors errors;
  if (!j.is_object()) {
    errors.Add(prefix, "must be an object (a compact rig)");
    return Fail(errors.Reply(what));
  }
  Result<Rig> rig = CompactRigFromJson(j, ContractCompactRigOptions());
  if (!rig) {
    errors.Add(prefix.empty() ? rig.error() : rig.error().WithFieldPrefix(prefix));
    return Fail(errors.Reply(what));
  }
  if (rig->name.empty()) rig->name = "rig";
  return std::move(*rig);
}

// ---- solve options ----------------------------------------------------------------------

namespace {

bool IsInteger(const json& v) { return v.is_number_integer() || v.is_number_unsigned(); }

// Whether `v` is a finite number in [lo, hi]; if not, the error added (one message for every
// range of a request body).
bool CheckIn(double v, const std::string& field, double lo, double hi, Errors* errors) {
  if (std::isfinite(v) && v >= lo && v <= hi) return true;
  errors->Add(field, fmt::format("must be a number in [{}, {}]", lo, hi));
  return false;
}

// A number in [lo, hi] (or an error added).
std::optional<double> NumberIn(const json& v, const std::string& field, double lo, double hi,
                               Errors* errors) {
  const double x = v.is_number() ? v.get<double>() : std::numeric_limits<double>::quiet_NaN();
  if (!CheckIn(x, field, lo, hi, errors)) return std::nullopt;
  return x;
}

std::optional<NamedField> NameAt(const json& v, const std::string& field, Errors* errors) {
  if (!v.is_string() || v.get_ref<const std::string&>().empty() ||
      NameLength(v.get_ref<const std::string&>()) > kMaxBlendshapeNameLength) {
    errors->Add(field, fmt::format("must be a blendshape name (a string of 1..{} characters)",
                                   kMaxBlendshapeNameLength));
    return std::nullopt;
  }
  return NamedField{v.get<std::string>(), field};
}

void ParseBlendshapeList(const json& v, const std::string& field, SolveOptionsInput* in,
                         Errors* errors) {
  if (!v.is_array() || v.empty()) {
    errors->Add(field, "must be a non-empty array of blendshape names");
    return;
  }
  in->blendshapes.emplace();
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (auto n = NameAt(v[i], Index(field, i), errors)) in->blendshapes->push_back(*n);
  }
}

void ParseSymmetricJson(const json& v, const std::string& field, SolveOptionsInput* in,
                        Errors* errors) {
  if (!v.is_array()) {
    errors->Add(field, "must be an array of name pairs");
    return;
  }
  for (std::size_t i = 0; i < v.size(); ++i) {
    const json& pair = v[i];
    const std::string pf = Index(field, i);
    if (!pair.is_array() || pair.size() != 2) {
      errors->Add(pf, "must be a pair [a, b] of blendshape names");
      continue;
    }
    auto a = NameAt(pair[0], Index(pf, 0), errors);
    auto b = NameAt(pair[1], Index(pf, 1), errors);
    if (a && b) in->symmetric.push_back({*a, *b});
  }
}

void ParseRestWeights(const json& v, const std::string& field, SolveOptionsInput* in,
                      Errors* errors) {
  if (!v.is_object()) {
    errors->Add(field, "must be an object of blendshape name -> weight");
    return;
  }
  for (auto w = v.begin(); w != v.end(); ++w) {
    const std::string wf = Join(field, w.key());
    if (auto value = NumberIn(w.value(), wf, 0.0, 1.0, errors)) {
      in->w0.push_back({NamedField{w.key(), wf}, *value});
    }
  }
}

void ParseFeatureWeights(const json& v, const std::string& field, SolveOptionsInput* in,
                         Errors* errors) {
  if (!v.is_object()) {
    errors->Add(field, "must be an object of feature -> weight");
    return;
  }
  if (Status s = CheckFields(v, field, {kFeatureNames[0], kFeatureNames[1], kFeatureNames[2]});
      !s.ok()) {
    errors->Add(s);
  }
  for (int i = 0; i < kNumFeatures; ++i) {
    const std::string_view name = kFeatureNames[static_cast<std::size_t>(i)];
    if (auto f = v.find(name); f != v.end()) {
      if (auto w = NumberIn(*f, Join(field, name), 0.0, kMaxFeatureWeight, errors)) {
        in->feature_weights(i) = *w;
      }
    }
  }
  if (in->feature_weights.maxCoeff() <= 0.0) {
    errors->Add(field, "at least one feature weight must be positive");
  }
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

}  // namespace

SolveOptionsInput ParseOptionsJson(const json& o, const std::string& prefix, Errors* errors) {
  SolveOptionsInput in;
  in.given = true;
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
    ParseBlendshapeList(*it, Join(prefix, "blendshapes"), &in, errors);
  }
  if (auto it = o.find("symmetric"); it != o.end()) {
    ParseSymmetricJson(*it, Join(prefix, "symmetric"), &in, errors);
  }
  if (auto it = o.find("regularization"); it != o.end()) {
    if (auto v = NumberIn(*it, Join(prefix, "regularization"), 0.0, kMaxRegularization, errors)) {
      in.regularization = *v;
    }
  }
  if (auto it = o.find("w0"); it != o.end()) ParseRestWeights(*it, Join(prefix, "w0"), &in, errors);
  if (auto it = o.find("feature_weights"); it != o.end()) {
    ParseFeatureWeights(*it, Join(prefix, "feature_weights"), &in, errors);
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

SolveOptionsInput ParseOptionsQuery(const HttpRequest& req, Errors* errors) {
  SolveOptionsInput in;
  for (const char* name : {"regularization", "max_iterations", "blendshapes", "symmetric"}) {
    in.given = in.given || req.Query(name).has_value();
  }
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
      if (name.empty() || NameLength(name) > kMaxBlendshapeNameLength) {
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

namespace {

// The `left` / `right` override of one target (`side` "left" or "right"), its members not
// given taken from the target `f`; nullopt (errors added) when invalid.
std::optional<CornerTarget> ParseCornerTarget(const json& v, const std::string& field,
                                              const double f[3], Errors* errors) {
  if (!v.is_object()) {
    errors->Add(field, "must be an object {lip_corner_angle, lip_corner_extension}");
    return std::nullopt;
  }
  bool ok = true;
  for (auto it = v.begin(); it != v.end(); ++it) {
    if (it.key() == kFeatureNames[kDentalShow]) {
      errors->Add(Join(field, it.key()),
                  "is shared by both corners: set it on the target, not on one side");
      ok = false;
    } else if (it.key() != kFeatureNames[kLipCornerAngle] &&
               it.key() != kFeatureNames[kLipCornerExtension]) {
      errors->Add(Join(field, it.key()),
                  "is not a per-side feature (lip_corner_angle, lip_corner_extension)");
      ok = false;
    }
  }
  CornerTarget c{f[kLipCornerAngle], f[kLipCornerExtension]};
  if (auto it = v.find(kFeatureNames[kLipCornerAngle]); it != v.end()) {
    auto a = NumberIn(*it, Join(field, kFeatureNames[kLipCornerAngle]), -180.0, 180.0, errors);
    ok = ok && a.has_value();
    if (a) c.lip_corner_angle = *a;
  }
  if (auto it = v.find(kFeatureNames[kLipCornerExtension]); it != v.end()) {
    auto e = NumberIn(*it, Join(field, kFeatureNames[kLipCornerExtension]), 0.0, kMaxTargetLength,
                      errors);
    ok = ok && e.has_value();
    if (e) c.lip_corner_extension = *e;
  }
  if (!ok) return std::nullopt;
  return c;
}

}  // namespace

std::vector<FeatureVector> ParseTargets(const json& body, Errors* errors,
                                        std::vector<SideTargets>* sides) {
  std::vector<FeatureVector> targets;
  sides->clear();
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
  sides->reserve(it->size());
  for (std::size_t i = 0; i < it->size(); ++i) {
    const std::string field = Index("targets", i);
    const json& target = (*it)[i];
    // The point itself: the target without its per-side members.
    json point = target;
    if (point.is_object()) {
      point.erase("left");
      point.erase("right");
    }
    double f[3] = {0, 0, 0};
    if (Status s = FeaturesFromJson(point, field, f); !s.ok()) {
      errors->Add(s);
      continue;
    }
    // FeaturesFromJson bounds the angle to [-180, 180] and the lengths below; the lengths'
    // upper limit is the one a side's extension has (ParseCornerTarget), with its message.
    bool ok = true;
    for (int k : {kLipCornerExtension, kDentalShow}) {
      ok = CheckIn(f[k], Join(field, kFeatureNames[static_cast<std::size_t>(k)]), 0.0,
                   kMaxTargetLength, errors) &&
           ok;
    }
    SideTargets side;
    if (auto l = target.find("left"); l != target.end()) {
      side.left = ParseCornerTarget(*l, Join(field, "left"), f, errors);
      ok = ok && side.left.has_value();
    }
    if (auto r = target.find("right"); r != target.end()) {
      side.right = ParseCornerTarget(*r, Join(field, "right"), f, errors);
      ok = ok && side.right.has_value();
    }
    if (ok) {
      targets.emplace_back(f[0], f[1], f[2]);
      sides->push_back(side);
    }
  }
  return targets;
}

// ---- GLB uploads ------------------------------------------------------------------------

namespace {

constexpr std::array<std::string_view, 6> kLandmarkParams = {
    "upper_lip",          "lower_lip",  "mouth_corner_left",
    "mouth_corner_right", "pupil_left", "pupil_right"};

void ParseLandmarks(const HttpRequest& req, GltfRigSpec* spec, Errors* errors) {
  LandmarkRef* slots[] = {&spec->upper_lip, &spec->lower_lip,  &spec->mouth_corner_left,
                          nullptr,          &spec->pupil_left, &spec->pupil_right};
  for (std::size_t i = 0; i < kLandmarkParams.size(); ++i) {
    const std::string param(kLandmarkParams[i]);
    const std::string field = "query." + param;
    auto text = QueryString(req, param, 256);
    if (!text) {
      errors->Add(text.error());
      continue;
    }
    if (!*text) {
      if (slots[i] != nullptr) errors->Add(field, "is required for a model/gltf-binary upload");
      continue;
    }
    auto ref = ParseLandmarkRef(**text);
    if (!ref) {
      errors->Add(field, ref.error().message());
      continue;
    }
    if (slots[i] != nullptr) {
      *slots[i] = *ref;
    } else {
      spec->mouth_corner_right = *ref;
    }
  }
}

}  // namespace

GlbUploadQuery ParseGlbUploadQuery(const HttpRequest& req, Errors* errors) {
  GlbUploadQuery out;
  if (auto m = QueryInt(req, "mesh", 0, std::numeric_limits<std::int32_t>::max()); !m) {
    errors->Add(m.error());
  } else if (*m) {
    out.mesh = static_cast<int>(**m);
  }
  if (auto n = QueryString(req, "name", kMaxRigNameLength); !n) {
    errors->Add(n.error());
  } else if (*n) {
    if ((*n)->empty()) {
      errors->Add("query.name", "must not be empty");
    } else {
      out.name = **n;
    }
  }
  ParseLandmarks(req, &out.spec, errors);
  if (auto text = req.Query("up")) {
    auto ref = ParseLandmarkRef(*text);
    if (!ref || ref->kind != LandmarkRef::Kind::kPoint || ref->point.norm() == 0.0) {
      errors->Add("query.up", "must be a non-zero direction x,y,z");
    } else {
      out.up = ref->point;
    }
  }
  return out;
}

void ApplyGlbDefaults(std::string_view glb, GlbUploadQuery* upload) {
  const std::span<const std::uint8_t> bytes(reinterpret_cast<const std::uint8_t*>(glb.data()),
                                            glb.size());
  const Result<GlbInfo> info = InspectGlb(bytes);
  int mesh = 0;
  std::string name;
  if (upload->mesh) {
    mesh = *upload->mesh;
  } else if (info && info->first_morph_mesh >= 0) {
    mesh = info->first_morph_mesh;
  }
  if (info) {
    name = info->scene_name;
    if (name.empty() && mesh >= 0 && static_cast<std::size_t>(mesh) < info->meshes.size()) {
      name = info->meshes[static_cast<std::size_t>(mesh)].name;
    }
  }
  name = name.substr(0, kMaxRigNameLength);
  upload->spec.mesh = mesh;
  upload->spec.name = upload->name.value_or(name.empty() ? "rig" : name);
}

}  // namespace smiled::server::rig_api
