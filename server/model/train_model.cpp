#include "server/model/train_model.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <map>
#include <optional>
#include <utility>

#include <fmt/format.h>

#include "server/model/model_json.h"

namespace smiled::server {
namespace {

ModelVersion Failed(std::string reason) {
  ModelVersion out;
  out.outcome = TrainOutcome::kFailed;
  out.reason = std::move(reason);
  return out;
}

ModelVersion Cancelled() {
  ModelVersion out;
  out.outcome = TrainOutcome::kCancelled;
  out.reason = "cancelled: the server is stopping";
  return out;
}

// A kDataProblem naming `ids` (sorted, at most kMaxProblemFaces of them).
ModelVersion DataProblem(std::string reason, std::vector<std::string> ids) {
  ModelVersion out;
  out.outcome = TrainOutcome::kDataProblem;
  out.reason = std::move(reason);
  std::sort(ids.begin(), ids.end());
  out.faces_total = static_cast<std::int64_t>(ids.size());
  if (ids.size() > kMaxProblemFaces) ids.resize(kMaxProblemFaces);
  out.faces = std::move(ids);
  return out;
}

// "f001, f002" or "f001, f002, ... (31 in all)": the first few ids of a data problem.
std::string IdList(const std::vector<std::string>& ids) {
  constexpr std::size_t kShown = 5;
  std::string out;
  for (std::size_t i = 0; i < ids.size() && i < kShown; ++i) out += (i ? ", " : "") + ids[i];
  if (ids.size() > kShown) out += fmt::format(", ... ({} in all)", ids.size());
  return out;
}

// Stored faces outside kFeatureBounds (the parser refuses them, so they came by other
// means). No scaling survives a feature near 1e300 (the range or the sd overflows), and a
// face far outside what a rig can show is a typo, not a smile: a data problem naming them.
std::optional<ModelVersion> FacesOutOfBounds(const storage::TrainingSnapshot& snapshot) {
  std::vector<std::string> ids;
  std::string first;
  for (const auto& f : snapshot.faces) {
    const FeatureVector& x = f.face.features;
    if (Status s = CheckFeatureBounds(x.data(), "features"); !s.ok()) {
      for (std::size_t j = 0; ids.empty() && j < kFeatureNames.size(); ++j) {
        if (s.field() == "features." + std::string(kFeatureNames[j])) {
          first = fmt::format("face {} has {} = {:g}, which {}", f.face.id, kFeatureNames[j],
                              x(static_cast<Eigen::Index>(j)), s.message());
        }
      }
      ids.push_back(f.face.id);
    }
  }
  if (ids.empty()) return std::nullopt;
  std::sort(ids.begin(), ids.end());
  return DataProblem(
      fmt::format("{} stored face{} outside the plausible range of facial space, so no scaling "
                  "can be fitted ({}): {}. Correct the face{} with PUT /v1/faces/{{id}}, then "
                  "retrain",
                  ids.size(), ids.size() == 1 ? " lies" : "s lie", first, IdList(ids),
                  ids.size() == 1 ? "" : "s"),
      ids);
}

// Stored faces that all lie at one point up to rounding (issue 19: a spread of 1e-12): the
// scaling stretches each feature's range to the unit interval, so without this the noise
// would be trained on as if it were a survey. "One point" is relative to each feature's
// scale: every feature's range is at most kNearlyCoincident x max(|lower|, |upper|, its
// unit), the unit being 1 (degrees, IPD). Faces exactly at one point (every range 0) are
// the same problem, whatever r: with r = auto the radius would be 0, and with an explicit r
// every face would be every other's neighbour (a probe trained four "levels" on one point).
// Fewer than two faces are not a survey of anything.
constexpr double kNearlyCoincident = 1e-9;
std::optional<ModelVersion> FacesNearlyCoincide(const storage::TrainingSnapshot& snapshot) {
  if (snapshot.faces.size() < 2) return std::nullopt;
  FeatureVector lower = snapshot.faces.front().face.features;
  FeatureVector upper = lower;
  for (const auto& f : snapshot.faces) {
    lower = lower.cwiseMin(f.face.features);
    upper = upper.cwiseMax(f.face.features);
  }
  double widest = 0.0;
  for (Eigen::Index j = 0; j < lower.size(); ++j) {
    const double scale = std::max({std::abs(lower(j)), std::abs(upper(j)), 1.0});
    const double spread = (upper(j) - lower(j)) / scale;
    if (!(spread <= kNearlyCoincident)) return std::nullopt;
    widest = std::max(widest, upper(j) - lower(j));
  }
  std::vector<std::string> ids;
  for (const auto& f : snapshot.faces) ids.push_back(f.face.id);
  const std::string how =
      widest == 0.0
          ? std::string("every feature is exactly equal")
          : fmt::format(
                "every feature's range is at most {:g} of its magnitude; the widest is {:g}",
                kNearlyCoincident, widest);
  return DataProblem(  // sorts the ids
      fmt::format("all {} stored faces lie at one point of facial space ({}), so there is no "
                  "survey to learn from: {}. Give the faces distinct features (PUT "
                  "/v1/faces/{{id}}), then retrain. Faces: {}",
                  ids.size(), how,
                  widest == 0.0 ? "no scaling or neighbourhood can separate them"
                                : "scaling would stretch rounding noise over the whole space",
                  IdList(ids)),
      ids);
}

// Model::Create failed resolving r = auto (PvlData::AutoRadius: OutOfRange "r" when the
// median distance to the n-th nearest face is 0, InvalidArgument "n" when there are not
// more than n used faces). Both are properties of the used faces: say which.
std::optional<ModelVersion> AutoRadiusProblem(const Status& error, const PvlOptions& pvl,
                                              const std::vector<ModelFace>& faces) {
  if (pvl.r) return std::nullopt;
  if (error.code() == StatusCode::kInvalidArgument && error.field() == "n") {
    std::vector<std::string> ids;
    for (const ModelFace& f : faces) ids.push_back(f.id);
    return DataProblem(
        fmt::format("only {} face{} used (rated often enough and not excluded), and r = auto "
                    "needs more than n = {}: the radius is taken from each face's n-th nearest "
                    "other face. Rate more faces, lower n, or set r explicitly",
                    faces.size(), faces.size() == 1 ? " is" : "s are", pvl.n),
        std::move(ids));
  }
  if (error.code() != StatusCode::kOutOfRange || error.field() != "r") return std::nullopt;
  // Faces at exactly the same point, grouped; a face sharing its point with n or more others
  // has its n-th nearest neighbour at distance 0.
  std::map<std::array<double, 3>, std::vector<std::string>> at;
  for (const ModelFace& f : faces)
    at[{f.features[0], f.features[1], f.features[2]}].push_back(f.id);
  std::vector<std::string> ids;
  std::size_t points = 0;
  for (const auto& [point, group] : at) {
    if (static_cast<int>(group.size()) <= pvl.n) continue;
    ++points;
    ids.insert(ids.end(), group.begin(), group.end());
  }
  if (ids.empty()) {  // nearly, not exactly, coincident: every used face is involved
    for (const ModelFace& f : faces) ids.push_back(f.id);
  }
  std::sort(ids.begin(), ids.end());
  return DataProblem(
      fmt::format("{} of the {} used faces share their point of facial space with at least n = "
                  "{} others ({} distinct point{}), so the distance to the n-th nearest face is 0 "
                  "for most faces and r = auto ({} x its median) is 0: PVL cannot form a "
                  "neighbourhood. Give the faces distinct features (PUT /v1/faces/{{id}}), or "
                  "set r explicitly. Faces: {}",
                  ids.size(), faces.size(), pvl.n, points, points == 1 ? "" : "s",
                  pvl.r_auto_factor, IdList(ids)),
      ids);
}

// DESIGN §3: aggregates → pending / excluded / used, in snapshot order.
Result<SuppressionResult> SuppressFaces(const storage::TrainingSnapshot& snapshot,
                                        const SuppressionOptions& options) {
  std::vector<FaceAggregate> aggregates;
  aggregates.reserve(snapshot.faces.size());
  for (const auto& f : snapshot.faces) {
    auto agg = f.aggregate.ToAggregate();
    if (!agg) {
      return Unexpected(
          Status(agg.error().code(), "face " + f.face.id + ": " + agg.error().message()));
    }
    aggregates.push_back({f.face.id, *agg});
  }
  return Suppress(aggregates, options);
}

// The scaling is fitted to the whole stimulus set (its bounding box), DESIGN §2, after
// FacesOutOfBounds found every face inside kFeatureBounds.
Result<Scaling> FitScaling(const storage::TrainingSnapshot& snapshot, ScalingMethod method) {
  Eigen::MatrixXd stimuli(static_cast<Eigen::Index>(snapshot.faces.size()), 3);
  for (std::size_t i = 0; i < snapshot.faces.size(); ++i) {
    stimuli.row(static_cast<Eigen::Index>(i)) = snapshot.faces[i].face.features.transpose();
  }
  return Scaling::Fit(method, stimuli);
}

// The pooled within-face sd of the used faces with n >= 2: sqrt(Σ m2 / Σ (n − 1)); 0 when
// none has two ratings.
double PooledSd(const SuppressionResult& verdicts) {
  double m2 = 0.0;
  double df = 0.0;
  for (const FaceVerdict& v : verdicts.faces) {
    if (v.status != FaceStatus::kUsed || v.n < 2 || !v.sd) continue;
    m2 += *v.sd * *v.sd * static_cast<double>(v.n - 1);
    df += static_cast<double>(v.n - 1);
  }
  return df > 0 ? std::sqrt(m2 / df) : 0.0;
}

// The used faces in their bins, ordered by id, with n and se (the header's fallback rule).
std::vector<ModelFace> BinnedFaces(const storage::TrainingSnapshot& snapshot,
                                   const SuppressionResult& verdicts, const RebinResult& rebin) {
  const double pooled_sd = PooledSd(verdicts);
  std::map<std::string, std::size_t> row_of;
  for (std::size_t i = 0; i < verdicts.faces.size(); ++i) row_of[verdicts.faces[i].id] = i;
  std::vector<ModelFace> faces;
  for (const Bin& b : rebin.bins) {
    for (const std::string& id : b.face_ids) {
      const std::size_t row = row_of.at(id);
      ModelFace mf;
      mf.id = id;
      const FeatureVector& f = snapshot.faces[row].face.features;
      std::copy(f.begin(), f.end(), mf.features);
      const FaceVerdict& v = verdicts.faces[row];
      mf.mean = v.mean;
      mf.bin = static_cast<int>(b.index);
      mf.n = v.n;
      if (v.n >= 2 && v.sd && *v.sd > 0 && v.se) {
        mf.se = *v.se;
      } else {
        mf.se = pooled_sd / std::sqrt(static_cast<double>(std::max<std::int64_t>(v.n, 1)));
        mf.se_pooled = true;
      }
      faces.push_back(std::move(mf));
    }
  }
  std::sort(faces.begin(), faces.end(),
            [](const ModelFace& a, const ModelFace& b) { return a.id < b.id; });
  return faces;
}

// DESIGN §11: fits θ on the used faces; a failed fit leaves the document without a
// perception model, and says why.
void FitPerception(const TrainModelOptions& options, double pooled_sd,
                   const std::function<bool()>& stopped, ModelDocument* doc) {
  if (!options.fit_perception) {
    doc->perception.reset();
    doc->perception_note = "the perception model was not fitted (turned off for this training)";
    return;
  }
  PerceptionFitSummary summary;
  auto model = PerceptionModel::Fit(PerceptionDataOf(*doc), options.perception, &summary, stopped);
  if (!model && stopped()) return;  // the caller asks again and ends the run
  if (!model) {
    doc->perception.reset();
    doc->perception_note = "the perception fit failed: " + model.error().ToString();
    return;
  }
  if (stopped()) return;  // the caller asks again and ends the run
  PerceptionDocument p;
  p.theta = model->hyperparameters();
  p.log_marginal_likelihood = model->log_marginal_likelihood();
  Result<LooDiagnostics> loo = model->LeaveOneOut(stopped);
  if (!loo) return;  // only cancelled: the caller asks again and ends the run
  p.loo_rmse = loo->rmse;
  p.loo_coverage90 = loo->coverage90;
  p.fit = summary;
  p.fit.seconds = 0.0;  // not persisted: the document is a pure function of its input
  p.pooled_sd = pooled_sd;
  p.min_confidence = options.min_confidence;
  doc->perception = std::move(p);
}

// The document from the built model: the per-level PVL reports and perception estimates
// come from the classifiers and covers Model::Create built.
std::string Render(const Model& m, ModelReport& report) {
  report.defaults = m.default_params();
  for (int level = 0; level < static_cast<int>(m.labels().size()); ++level) {
    report.levels.push_back(m.level_report(level));
  }
  if (m.perception()) {
    report.boundaries = m.boundaries();
    for (int level = 0; level < static_cast<int>(m.labels().size()); ++level) {
      auto estimate = m.DefaultReport(level);
      if (!estimate) {
        report.perception_levels.clear();
        report.perception_error = "estimates unavailable: " + estimate.error().ToString();
        break;
      }
      report.perception_levels.push_back(*estimate);
    }
  }
  return ModelDocumentToJson(m.document(), report);
}

ModelVersion Train(const storage::TrainingSnapshot& snapshot, const TrainModelOptions& options,
                   const ModelStamp& stamp, const std::function<bool()>& cancelled) {
  const auto stopped = [&cancelled] { return cancelled && cancelled(); };
  if (stopped()) return Cancelled();
  auto verdicts = SuppressFaces(snapshot, options.suppression);
  if (!verdicts) return Failed(verdicts.error().ToString());
  if (snapshot.faces.empty()) {
    ModelVersion out;
    out.outcome = TrainOutcome::kNoData;
    out.reason = "no faces are stored yet";
    return out;
  }
  if (auto problem = FacesOutOfBounds(snapshot)) return std::move(*problem);
  if (auto problem = FacesNearlyCoincide(snapshot)) return std::move(*problem);
  auto scaling = FitScaling(snapshot, options.scaling);
  if (!scaling) {
    return DataProblem("the faces' features cannot be scaled (" + scaling.error().message() + ")",
                       {});
  }

  std::vector<FaceMean> means;
  for (const FaceVerdict& v : verdicts->faces) {
    if (v.status == FaceStatus::kUsed)
      means.push_back({v.id, v.mean, v.n, v.sd.value_or(std::numeric_limits<double>::quiet_NaN())});
  }
  auto rebin = Rebin(means, options.rebin);
  if (!rebin) return Failed(rebin.error().ToString());
  if (stopped()) return Cancelled();
  if (rebin->k == 0) {
    ModelVersion out;
    out.outcome = TrainOutcome::kInsignificant;
    out.rejected_k = rebin->rejected;
    out.reason = rebin->reason;  // "no k in [2, k_max] is significant at alpha=...: k=4: ..."
    return out;
  }

  ModelDocument doc;
  doc.version = stamp.version;
  doc.created_at = stamp.created_at;
  doc.fingerprint = stamp.fingerprint;
  doc.scaling = *scaling;
  doc.pvl_defaults = options.pvl;
  for (const Bin& b : rebin->bins) doc.labels.push_back(b.label);
  doc.faces = BinnedFaces(snapshot, *verdicts, *rebin);
  FitPerception(options, PooledSd(*verdicts), stopped, &doc);
  if (stopped()) return Cancelled();

  ModelReport report;
  report.rebin = options.rebin;
  report.min_responses = options.suppression.min_responses;
  report.faces = static_cast<std::int64_t>(snapshot.faces.size());
  report.responses = snapshot.responses;
  report.suppression = std::move(*verdicts);
  report.bins = std::move(*rebin);
  // Model::Create trains the classifiers once; the document is written from them.
  const std::vector<ModelFace> used = doc.faces;
  auto model = Model::Create(
      std::move(doc), [&report](const Model& m) { return Render(m, report); }, cancelled);
  if (!model && stopped()) return Cancelled();
  ModelVersion out;
  if (!model) {
    if (auto problem = AutoRadiusProblem(model.error(), options.pvl, used))
      out = *problem;
    else
      out = Failed(model.error().ToString());
  }
  out.rejected_k = report.bins.rejected;
  if (!model) return out;
  out.outcome = TrainOutcome::kPublished;
  out.model = std::move(*model);
  out.levels = std::move(report.levels);
  return out;
}

}  // namespace

std::string_view TrainOutcomeName(TrainOutcome outcome) {
  switch (outcome) {
    case TrainOutcome::kPublished:
      return "published";
    case TrainOutcome::kUnchanged:
      return "unchanged";
    case TrainOutcome::kInsignificant:
      return "insignificant";
    case TrainOutcome::kNoData:
      return "no_data";
    case TrainOutcome::kDataProblem:
      return "data_problem";
    case TrainOutcome::kFailed:
      return "failed";
    case TrainOutcome::kCancelled:
      return "cancelled";
  }
  return "failed";
}

Status TrainModelOptions::Validate() const {
  if (Status s = suppression.Validate(); !s.ok()) return s;
  if (Status s = rebin.Validate(); !s.ok()) return s;
  if (Status s = pvl.Validate(); !s.ok()) return s;
  if (Status s = perception.Validate(); !s.ok()) return s.WithFieldPrefix("perception");
  if (Status s = Calibration{min_confidence, RegionKind::kPvl}.Validate(); !s.ok()) return s;
  return Status::Ok();
}

namespace {
// Every field of the fit (a version 1 of the perception model; an upgrade from a build
// without it changes every fingerprint, so the first start retrains).
std::string PerceptionFingerprint(const PerceptionFitOptions& o) {
  return fmt::format("v1:{:a},{:a},{:a},{:a},{:a},{:a},{},{},{:a}", o.min_length_scale,
                     o.max_length_scale, o.min_signal_sd, o.max_signal_sd, o.min_noise_sd,
                     o.max_noise_sd, o.starts, o.max_iterations, o.gradient_tolerance);
}
}  // namespace

std::string TrainModelOptions::Fingerprint() const {
  // A restart with other settings retrains even though the data are the same.
  std::string label_text;
  for (const auto& [k, names] : rebin.labels) {
    label_text += std::to_string(k) + ":";
    for (const auto& n : names) label_text += n + ",";
  }
  return fmt::format(
      "min={} se={} fence={:a} kmax={} alpha={:a} anova={} posthoc={} "
      "labels={} m={} n={} t={:a} r={} rf={:a} scaling={} gp={} c={:a}{}",
      suppression.min_responses, suppression.exclude_se_outliers, suppression.fence_multiplier,
      rebin.k_max, rebin.alpha, AnovaMethodName(rebin.anova), PosthocMethodName(rebin.posthoc),
      label_text, MKey(pvl), pvl.n, pvl.t, pvl.r ? fmt::format("{:a}", *pvl.r) : "auto",
      pvl.r_auto_factor, ScalingMethodName(scaling), PerceptionFingerprint(perception),
      min_confidence, fit_perception ? "" : " gp=off");
}

std::string ModelFingerprint(const storage::TrainingSnapshot& snapshot,
                             const TrainModelOptions& options) {
  return fmt::format("{}|{}", snapshot.fingerprint, StableHash(options.Fingerprint()));
}

ModelVersion TrainModel(const storage::TrainingSnapshot& snapshot, const TrainModelOptions& options,
                        const ModelStamp& stamp, const std::function<bool()>& cancelled) {
  try {
    return Train(snapshot, options, stamp, cancelled);
  } catch (const std::exception& e) {
    // Core reports errors as Status; this is the last line of defence (e.g. bad_alloc).
    return Failed(std::string("internal error: ") + e.what());
  }
}

}  // namespace smiled::server
