#include "server/model/model_json.h"

#include <cmath>
#include <limits>
#include <utility>

#include <fmt/format.h>

namespace smiled::server {
namespace {

using nlohmann::json;

Status Bad(const std::string& field, const std::string& what) {
  return {StatusCode::kDataLoss, "model document: " + what, field};
}

Result<Eigen::VectorXd> VectorFromFeatures(const json& j, const std::string& field) {
  double v[3];
  if (Status s = FeaturesFromJson(j, field, v); !s.ok()) return Unexpected(s);
  Eigen::VectorXd out(3);
  out << v[0], v[1], v[2];
  return out;
}

Result<ModelDocument> ParseModelDocumentOrThrow(std::string text);

json FeaturesFromVector(const Eigen::VectorXd& v) {
  const double a[3] = {v(0), v(1), v(2)};
  return FeaturesToJson(a);
}

// JSON numbers must be finite; NaN/inf become null.
json Number(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

// A test statistic that may be +inf (perfect separation: every bin constant, the bin
// means differ; F and q are +inf and p is 0, as SciPy answers). JSON has no infinity, and
// null already means "not computed", so +inf is written as the string "inf" (the contract:
// proto/openapi.json Anova.f, PosthocPair.q). The statistics tables are the report's
// description of the bins: the parser never reads them back, so a restored version with
// F = "inf" rebuilds like any other.
json Statistic(double v) { return std::isinf(v) && v > 0 ? json("inf") : Number(v); }

// One entry per label of `doc` (the parser reads the labels back from here), with the
// statistics of the report's bin when it has one.
json BinsJson(const ModelDocument& doc, const std::vector<Bin>& bins) {
  json out = json::array();
  for (std::size_t i = 0; i < doc.labels.size(); ++i) {
    if (i < bins.size()) {
      const Bin& b = bins[i];
      out.push_back({{"index", i},
                     {"label", doc.labels[i]},
                     {"lower", b.lower},
                     {"upper", b.upper},
                     {"mean", b.mean},
                     {"faces", b.face_ids}});
      continue;
    }
    json faces = json::array();
    for (const ModelFace& f : doc.faces) {
      if (f.bin == static_cast<int>(i)) faces.push_back(f.id);
    }
    out.push_back({{"index", i}, {"label", doc.labels[i]}, {"faces", faces}});
  }
  return out;
}

json PosthocJson(const ModelReport& r) {
  json pairs = json::array();
  for (const BinPair& p : r.bins.pairs) {
    pairs.push_back({{"a", p.a},
                     {"b", p.b},
                     {"diff", -p.comparison.diff},  // mean(b) - mean(a), a below b
                     {"q", Statistic(p.comparison.q)},
                     {"p_adj", p.comparison.p_adj},
                     {"significant", p.comparison.significant},
                     {"adjacent", p.comparison.b == p.comparison.a + 1}});
    if (p.p_selection) pairs.back()["p_selection"] = *p.p_selection;  // issue 19
  }
  return {{"method", std::string(PosthocMethodName(r.rebin.posthoc))},
          {"alpha", r.rebin.alpha},
          {"pairs", pairs}};
}

json AnovaJson(const std::optional<AnovaTable>& table) {
  if (!table) return nullptr;
  const AnovaTable& a = *table;
  return {{"method", std::string(AnovaMethodName(a.method))},
          {"ss_between", a.ss_between},
          {"ss_within", a.ss_within},
          {"df_between", a.df_between},
          {"df_within", a.df_within},
          {"ms_between", a.ms_between},
          {"ms_within", a.ms_within},
          {"f", Statistic(a.f)},
          {"p", a.p}};
}

json PvlJson(const ModelDocument& doc, const ModelReport& r) {
  json levels = json::object();
  for (std::size_t level = 0; level < r.levels.size() && level < doc.labels.size(); ++level) {
    const PvlLevelReport& l = r.levels[level];
    json margins = json::array();
    for (double m : l.margins) margins.push_back(Number(m));
    levels[doc.labels[level]] = {{"index", level},           {"m", l.params.m},
                                 {"positives", l.positives}, {"kept", l.kept},
                                 {"margins", margins},       {"negatives", l.negatives}};
  }
  // m_rule "positives" (the default, issue 19): each level keeps DefaultM of its positives
  // (levels.*.m), and defaults.m is the rule's floor (m_divisor its divisor); "fixed": every
  // level keeps defaults.m.
  const bool m_rule = !doc.pvl_defaults.m.has_value();
  json defaults = {{"m", m_rule ? kDefaultMFloor : *doc.pvl_defaults.m},
                   {"m_rule", m_rule ? "positives" : "fixed"},
                   {"r", r.defaults.r},
                   {"r_rule", doc.pvl_defaults.r ? "fixed" : "auto"},
                   {"r_auto_factor", doc.pvl_defaults.r_auto_factor},
                   {"n", r.defaults.n},
                   {"t", r.defaults.t}};
  if (m_rule) defaults["m_divisor"] = kDefaultMDivisor;
  return {{"defaults", std::move(defaults)}, {"levels", levels}};
}

json Numbers(const std::vector<double>& v) {
  json out = json::array();
  for (double x : v) out.push_back(Number(x));
  return out;
}

json PerceptionLevelsJson(const ModelDocument& doc, const ModelReport& r) {
  json levels = json::object();
  for (std::size_t level = 0; level < doc.labels.size(); ++level) {
    const auto& b = r.boundaries;
    json entry = {
        {"index", level},
        {"interval",
         {{"lower", level == 0 || level > b.size() ? json(nullptr) : Number(b[level - 1])},
          {"upper", level < b.size() ? Number(b[level]) : json(nullptr)}}}};
    if (level < r.perception_levels.size()) {
      const PerceptionLevelReport& l = r.perception_levels[level];
      entry["report"] = EstimateToJson(l.report);
      entry["pvl"] = EstimateToJson(l.pvl);
      entry["pvl"]["best_confidence"] = Number(l.best_confidence_pvl);
      entry["perception"] = EstimateToJson(l.perception);
      entry["perception"]["best_confidence"] = Number(l.best_confidence_perception);
    }
    levels[doc.labels[level]] = std::move(entry);
  }
  return levels;
}

json PerceptionJson(const ModelDocument& doc, const ModelReport& r) {
  if (!doc.perception) return {{"available", false}, {"note", doc.perception_note}};
  const PerceptionDocument& p = *doc.perception;
  json scales = json::array();
  for (Eigen::Index i = 0; i < p.theta.length_scales.size(); ++i) {
    scales.push_back(p.theta.length_scales(i));
  }
  json names = json::array();
  for (std::string_view n : kFeatureNames) names.push_back(std::string(n));
  json out = {{"available", true},
              {"kernel", std::string(kPerceptionKernel)},
              {"features", names},
              {"hyperparameters",
               {{"length_scales", scales},
                {"signal_sd", p.theta.signal_sd},
                {"noise_sd", p.theta.noise_sd},
                {"mean", p.theta.mean}}},
              {"log_marginal_likelihood", Number(p.log_marginal_likelihood)},
              {"loo", {{"rmse", Number(p.loo_rmse)}, {"coverage90", Number(p.loo_coverage90)}}},
              {"fit",
               {{"starts", p.fit.starts},
                {"iterations", p.fit.iterations},
                {"best_start", p.fit.best_start},
                {"message", p.fit.message}}},
              {"pooled_sd", Number(p.pooled_sd)},
              {"boundaries", Numbers(r.boundaries)},
              {"min_confidence", p.min_confidence},
              {"estimate_samples", kEstimateSamples},
              {"levels", PerceptionLevelsJson(doc, r)}};
  if (!r.perception_error.empty()) out["note"] = r.perception_error;
  return out;
}

json ExcludedJson(const SuppressionResult& s) {
  json excluded = json::array();
  for (const FaceVerdict& v : s.faces) {
    if (v.status != FaceStatus::kExcluded) continue;
    json e = {{"id", v.id}, {"reason", std::string(SuppressionReasonName(v.reason))}};
    if (v.se) e["se"] = *v.se;
    excluded.push_back(std::move(e));
  }
  return excluded;
}

}  // namespace

Status CheckFeatureBounds(const double features[3], const std::string& field) {
  for (int i = 0; i < 3; ++i) {
    const FeatureBound& b = kFeatureBounds[i];
    if (!(features[i] >= b.lower && features[i] <= b.upper)) {  // NaN fails too
      return Status::InvalidArgument(
          fmt::format("must be in [{}, {}]{}", b.lower, b.upper, b.unit),
          field + "." + std::string(kFeatureNames[static_cast<std::size_t>(i)]));
    }
  }
  return Status::Ok();
}

json RejectionToJson(const KRejection& r) {
  json j = {{"k", r.k}, {"detail", r.message}};
  switch (r.cause) {
    case RejectionCause::kTooFewDistinctMeans:
      j["reason"] = "too_few_faces";
      break;
    case RejectionCause::kTestUndefined:
      j["reason"] = "empty_bin";
      break;
    case RejectionCause::kAnovaNotSignificant:
      j["reason"] = "anova_not_significant";
      break;
    case RejectionCause::kAdjacentPairNotSignificant:
      j["reason"] = "posthoc_not_significant";
      break;
    case RejectionCause::kSelectionAnovaNotSignificant:
      j["reason"] = "selection_anova_not_significant";
      break;
    case RejectionCause::kSelectionAdjacentNotSignificant:
      j["reason"] = "selection_posthoc_not_significant";
      break;
  }
  if (r.anova_p && std::isfinite(*r.anova_p)) j["p"] = *r.anova_p;
  if (r.anova_p_selection) j["p_selection"] = *r.anova_p_selection;
  if (!r.adjacent_p_selection.empty()) {
    j["adjacent_p_selection"] = r.adjacent_p_selection;
    j["adjacent_draws"] = r.adjacent_draws;
  }
  return j;
}

std::string ModelDocumentToJson(const ModelDocument& doc, const ModelReport& r) {
  json training_set = json::array();
  for (const ModelFace& f : doc.faces) {
    json face = {
        {"id", f.id}, {"bin", f.bin}, {"mean", f.mean}, {"features", FeaturesToJson(f.features)}};
    if (f.n > 0) face["n"] = f.n;
    if (std::isfinite(f.se)) {
      face["se"] = f.se;
      face["se_rule"] = f.se_pooled ? "pooled" : "own";
    }
    training_set.push_back(std::move(face));
  }
  json rejected = json::array();
  for (const KRejection& k : r.bins.rejected) rejected.push_back(RejectionToJson(k));
  // Issue 19: the selection-aware p-values beside the classic ones, and what decided k.
  json anova = AnovaJson(r.bins.anova);
  if (anova.is_object() && r.bins.selection) anova["p_selection"] = r.bins.selection->anova.p;
  json k_decision = {{"by", std::string(KDecisionName(r.bins.decided_by))},
                     {"noise", std::string(NoiseModelName(r.rebin.selection.noise))},
                     {"draws", r.bins.draws},
                     {"stop_after", r.bins.stop_after},
                     {"seed", r.bins.seed}};
  if (!r.bins.selection_note.empty()) k_decision["note"] = r.bins.selection_note;
  const json document = {
      {"version", doc.version},
      {"created_at", doc.created_at},
      {"fingerprint", doc.fingerprint},
      {"k", r.bins.k},
      {"k_max", r.rebin.k_max},
      {"alpha", r.rebin.alpha},
      {"min_responses", r.min_responses},
      {"data",
       {{"faces", r.faces},
        {"used", r.suppression.used},
        {"pending", r.suppression.pending},
        {"excluded", r.suppression.excluded},
        {"responses", r.responses}}},
      {"scaling", ScalingToJson(doc.scaling)},
      {"bins", BinsJson(doc, r.bins.bins)},
      {"anova", anova},
      {"k_decision", k_decision},
      {"posthoc", PosthocJson(r)},
      {"rejected_k", rejected},
      {"excluded", ExcludedJson(r.suppression)},
      {"pvl", PvlJson(doc, r)},
      {"perception", PerceptionJson(doc, r)},
      {"training_set", training_set},
  };
  return document.dump();
}

json EstimateToJson(const RegionEstimate& e) {
  return {{"estimated_precision", {{"value", Number(e.precision)}, {"se", Number(e.precision_se)}}},
          {"variety", Number(e.variety)},
          {"samples", e.samples}};
}

std::string StableHash(std::string_view text) {
  std::uint64_t h = 14695981039346656037ull;
  for (unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ull;
  }
  static const char* kHex = "0123456789abcdef";
  std::string out(16, '0');
  for (int i = 15; i >= 0; --i, h >>= 4) out[static_cast<std::size_t>(i)] = kHex[h & 0xf];
  return out;
}

json FeaturesToJson(const double features[3]) {
  json j = json::object();
  for (int i = 0; i < 3; ++i)
    j[std::string(kFeatureNames[static_cast<std::size_t>(i)])] = features[i];
  return j;
}

namespace {

// The ranges of proto/openapi.json Features (an angle in degrees, lengths >= 0), for points
// that need not be faces (predictions, scaling bounds).
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr FeatureBound kAnyFeatures[3] = {
    {-180.0, 180.0, " degrees"}, {0.0, kInf, ""}, {0.0, kInf, ""}};

// Reads the three features of `j`, each a finite number inside `bounds`; the first error
// names its feature and the range that applies (a face's angle is refused as outside
// [-90, 90], not [-180, 180]).
Status ReadFeatures(const json& j, const std::string& field, const FeatureBound (&bounds)[3],
                    double out[3]) {
  if (!j.is_object()) return Status::InvalidArgument("must be an object", field);
  for (int i = 0; i < 3; ++i) {
    const std::string name(kFeatureNames[static_cast<std::size_t>(i)]);
    auto it = j.find(name);
    if (it == j.end()) return Status::InvalidArgument("is required", field + "." + name);
    if (!it->is_number()) return Status::InvalidArgument("must be a number", field + "." + name);
    out[i] = it->get<double>();
    if (!std::isfinite(out[i])) {
      return Status::InvalidArgument("must be finite", field + "." + name);
    }
    const FeatureBound& b = bounds[i];
    if (!(out[i] >= b.lower && out[i] <= b.upper)) {
      return Status::InvalidArgument(
          b.upper == kInf ? fmt::format("must be at least {}{}", b.lower, b.unit)
                          : fmt::format("must be in [{}, {}]{}", b.lower, b.upper, b.unit),
          field + "." + name);
    }
  }
  for (auto it = j.begin(); it != j.end(); ++it) {
    bool known = false;
    for (std::string_view name : kFeatureNames) known = known || it.key() == name;
    if (!known) return Status::InvalidArgument("is not a feature", field + "." + it.key());
  }
  return Status::Ok();
}

}  // namespace

Status FeaturesFromJson(const json& j, const std::string& field, double out[3]) {
  return ReadFeatures(j, field, kAnyFeatures, out);
}

Status FaceFeaturesFromJson(const json& j, const std::string& field, double out[3]) {
  return ReadFeatures(j, field, kFeatureBounds, out);
}

json ScalingToJson(const Scaling& scaling) {
  json j = {{"method", std::string(ScalingMethodName(scaling.method))},
            {"lower", FeaturesFromVector(scaling.lower)},
            {"upper", FeaturesFromVector(scaling.upper)}};
  if (scaling.method == ScalingMethod::kZScore) {
    j["mean"] = FeaturesFromVector(scaling.mean);
    j["sd"] = FeaturesFromVector(scaling.sd);
  }
  return j;
}

Result<Scaling> ScalingFromJson(const json& j) {
  if (!j.is_object() || !j.contains("method") || !j["method"].is_string()) {
    return Unexpected(Bad("scaling.method", "missing"));
  }
  auto method = ParseScalingMethod(j["method"].get<std::string>());
  if (!method) return Unexpected(method.error());
  auto lower = VectorFromFeatures(j.value("lower", json()), "scaling.lower");
  if (!lower) return Unexpected(lower.error());
  auto upper = VectorFromFeatures(j.value("upper", json()), "scaling.upper");
  if (!upper) return Unexpected(upper.error());
  Eigen::VectorXd mean, sd;
  if (*method == ScalingMethod::kZScore) {
    auto m = VectorFromFeatures(j.value("mean", json()), "scaling.mean");
    if (!m) return Unexpected(m.error());
    auto s = VectorFromFeatures(j.value("sd", json()), "scaling.sd");
    if (!s) return Unexpected(s.error());
    mean = *m;
    sd = *s;
  }
  return Scaling::FromParameters(*method, *lower, *upper, mean, sd);
}

Result<ModelDocument> ParseModelDocument(std::string text) {
  // The document is our own, but it comes back from disk or another replica: every type
  // mismatch is a DataLoss, never an exception.
  try {
    return ParseModelDocumentOrThrow(std::move(text));
  } catch (const json::exception& e) {
    return Unexpected(Bad("", std::string("malformed: ") + e.what()));
  }
}

}  // namespace smiled::server

namespace smiled::server {
namespace {

// "perception" of a document: nullopt when absent or "available": false (an old document,
// or a fit that failed); DataLoss when it claims a model but lacks θ.
Result<std::optional<PerceptionDocument>> ParsePerception(const json& p) {
  if (!p.is_object() || !p.value("available", false)) return std::nullopt;
  const json h = p.value("hyperparameters", json());
  if (!h.is_object() || !h.contains("length_scales") || !h["length_scales"].is_array()) {
    return Unexpected(Bad("perception.hyperparameters", "missing"));
  }
  PerceptionDocument out;
  const json& scales = h["length_scales"];
  out.theta.length_scales.resize(static_cast<Eigen::Index>(scales.size()));
  for (std::size_t i = 0; i < scales.size(); ++i) {
    out.theta.length_scales(static_cast<Eigen::Index>(i)) = scales[i].get<double>();
  }
  out.theta.signal_sd = h.at("signal_sd").get<double>();
  out.theta.noise_sd = h.at("noise_sd").get<double>();
  out.theta.mean = h.at("mean").get<double>();
  if (Status s = out.theta.Validate(3); !s.ok()) {
    return Unexpected(Bad("perception.hyperparameters." + s.field(), s.message()));
  }
  const auto number = [](const json& v) {
    return v.is_number() ? v.get<double>() : std::numeric_limits<double>::quiet_NaN();
  };
  out.log_marginal_likelihood = number(p.value("log_marginal_likelihood", json()));
  const json loo = p.value("loo", json::object());
  out.loo_rmse = number(loo.value("rmse", json()));
  out.loo_coverage90 = number(loo.value("coverage90", json()));
  const json fit = p.value("fit", json::object());
  out.fit.starts = fit.value("starts", 0);
  out.fit.iterations = fit.value("iterations", 0);
  out.fit.best_start = fit.value("best_start", 0);
  out.fit.message = fit.value("message", "");
  out.pooled_sd = number(p.value("pooled_sd", json()));
  out.min_confidence = p.value("min_confidence", kDefaultMinConfidence);
  return std::optional<PerceptionDocument>(std::move(out));
}

Result<ModelDocument> ParseModelDocumentOrThrow(std::string text) {
  json j = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) return Unexpected(Bad("", "not a JSON object"));
  ModelDocument doc;
  if (!j.contains("version") || !j["version"].is_number_integer()) {
    return Unexpected(Bad("version", "missing"));
  }
  doc.version = j["version"].get<std::int64_t>();
  doc.created_at = j.value("created_at", "");
  doc.fingerprint = j.value("fingerprint", "");
  const json& bins = j.value("bins", json());
  if (!bins.is_array() || bins.empty()) return Unexpected(Bad("bins", "missing"));
  for (const json& b : bins) {
    if (!b.is_object() || !b.contains("label") || !b["label"].is_string()) {
      return Unexpected(Bad("bins[].label", "missing"));
    }
    doc.labels.push_back(b["label"].get<std::string>());
  }
  const json& set = j.value("training_set", json());
  if (!set.is_array()) return Unexpected(Bad("training_set", "missing"));
  for (std::size_t i = 0; i < set.size(); ++i) {
    const json& f = set[i];
    const std::string field = "training_set[" + std::to_string(i) + "]";
    if (!f.is_object() || !f.contains("id") || !f["id"].is_string() || !f.contains("bin") ||
        !f["bin"].is_number_integer()) {
      return Unexpected(Bad(field, "needs id, bin and features"));
    }
    ModelFace face;
    face.id = f["id"].get<std::string>();
    face.bin = f["bin"].get<int>();
    face.mean = f.value("mean", 0.0);
    face.n = f.value("n", std::int64_t{0});
    if (auto se = f.find("se"); se != f.end() && se->is_number()) face.se = se->get<double>();
    face.se_pooled = f.value("se_rule", "own") == "pooled";
    if (Status s =
            FeaturesFromJson(f.value("features", json()), field + ".features", face.features);
        !s.ok()) {
      return Unexpected(s);
    }
    doc.faces.push_back(std::move(face));
  }
  auto scaling = ScalingFromJson(j.value("scaling", json()));
  if (!scaling) return Unexpected(scaling.error());
  doc.scaling = std::move(*scaling);
  const json pvl = j.value("pvl", json::object());
  const json defaults = pvl.is_object() ? pvl.value("defaults", json()) : json();
  if (!defaults.is_object()) return Unexpected(Bad("pvl.defaults", "missing"));
  // A document without m_rule predates the default rule: its m was fixed (8 by default).
  if (defaults.value("m_rule", "fixed") == "positives") {
    doc.pvl_defaults.m.reset();
  } else {
    doc.pvl_defaults.m = defaults.value("m", 8);
  }
  doc.pvl_defaults.n = defaults.value("n", 6);
  doc.pvl_defaults.t = defaults.value("t", 0.3);
  doc.pvl_defaults.r_auto_factor = defaults.value("r_auto_factor", 1.05);
  if (defaults.value("r_rule", "auto") == "auto") {
    doc.pvl_defaults.r.reset();
  } else {
    if (!defaults.contains("r") || !defaults["r"].is_number()) {
      return Unexpected(Bad("pvl.defaults.r", "missing"));
    }
    doc.pvl_defaults.r = defaults["r"].get<double>();
  }
  if (auto p = ParsePerception(j.value("perception", json())); !p) {
    return Unexpected(p.error());
  } else if (p->has_value()) {
    doc.perception = std::move(**p);
  } else {
    const json& section = j.value("perception", json());
    doc.perception_note = section.is_object() && section.value("note", "") != ""
                              ? section.value("note", "")
                              : "the document predates the perception model";
  }
  doc.json = std::move(text);
  return doc;
}

}  // namespace
}  // namespace smiled::server
