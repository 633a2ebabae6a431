#include "server/model/train_model.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <map>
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

// The scaling is fitted to the whole stimulus set (its bounding box), DESIGN §2. Every
// face must lie in kFeatureBounds: the parser refuses others, so one here was stored by
// other means, and is reported rather than trained on.
Result<Scaling> FitScaling(const storage::TrainingSnapshot& snapshot, ScalingMethod method) {
  Eigen::MatrixXd stimuli(static_cast<Eigen::Index>(snapshot.faces.size()), 3);
  for (std::size_t i = 0; i < snapshot.faces.size(); ++i) {
    const FeatureVector& f = snapshot.faces[i].face.features;
    if (Status s = CheckFeatureBounds(f.data(), "features"); !s.ok()) {
      return Unexpected(Status::InvalidArgument(
          fmt::format("stored face {}: {} {}", snapshot.faces[i].face.id, s.field(), s.message())));
    }
    stimuli.row(static_cast<Eigen::Index>(i)) = f.transpose();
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
void FitPerception(const TrainModelOptions& options, double pooled_sd, ModelDocument* doc) {
  PerceptionFitSummary summary;
  auto model = PerceptionModel::Fit(PerceptionDataOf(*doc), options.perception, &summary);
  if (!model) {
    doc->perception.reset();
    doc->perception_note = "the perception fit failed: " + model.error().ToString();
    return;
  }
  PerceptionDocument p;
  p.theta = model->hyperparameters();
  p.log_marginal_likelihood = model->log_marginal_likelihood();
  const LooDiagnostics loo = model->LeaveOneOut();
  p.loo_rmse = loo.rmse;
  p.loo_coverage90 = loo.coverage90;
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
                   const ModelStamp& stamp) {
  auto verdicts = SuppressFaces(snapshot, options.suppression);
  if (!verdicts) return Failed(verdicts.error().ToString());
  if (snapshot.faces.empty()) {
    ModelVersion out;
    out.outcome = TrainOutcome::kNoData;
    out.reason = "no faces are stored yet";
    return out;
  }
  auto scaling = FitScaling(snapshot, options.scaling);
  if (!scaling) return Failed(scaling.error().ToString());

  std::vector<FaceMean> means;
  for (const FaceVerdict& v : verdicts->faces) {
    if (v.status == FaceStatus::kUsed)
      means.push_back({v.id, v.mean, v.n, v.sd.value_or(std::numeric_limits<double>::quiet_NaN())});
  }
  auto rebin = Rebin(means, options.rebin);
  if (!rebin) return Failed(rebin.error().ToString());
  if (rebin->k == 0) {
    ModelVersion out;
    out.outcome = TrainOutcome::kInsignificant;
    out.rejected_k = rebin->rejected;
    out.reason = fmt::format("no k in [2, {}] is significant at alpha={}: {}", options.rebin.k_max,
                             options.rebin.alpha, rebin->reason);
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
  FitPerception(options, PooledSd(*verdicts), &doc);

  ModelReport report;
  report.rebin = options.rebin;
  report.min_responses = options.suppression.min_responses;
  report.faces = static_cast<std::int64_t>(snapshot.faces.size());
  report.responses = snapshot.responses;
  report.suppression = std::move(*verdicts);
  report.bins = std::move(*rebin);
  // Model::Create trains the classifiers once; the document is written from them.
  auto model =
      Model::Create(std::move(doc), [&report](const Model& m) { return Render(m, report); });
  ModelVersion out;
  out.rejected_k = report.bins.rejected;
  if (!model) {
    out.outcome = TrainOutcome::kFailed;
    out.reason = model.error().ToString();
    return out;
  }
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
    case TrainOutcome::kFailed:
      return "failed";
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
      "labels={} m={} n={} t={:a} r={} rf={:a} scaling={} gp={} c={:a}",
      suppression.min_responses, suppression.exclude_se_outliers, suppression.fence_multiplier,
      rebin.k_max, rebin.alpha, AnovaMethodName(rebin.anova), PosthocMethodName(rebin.posthoc),
      label_text, pvl.m, pvl.n, pvl.t, pvl.r ? fmt::format("{:a}", *pvl.r) : "auto",
      pvl.r_auto_factor, ScalingMethodName(scaling), PerceptionFingerprint(perception),
      min_confidence);
}

std::string ModelFingerprint(const storage::TrainingSnapshot& snapshot,
                             const TrainModelOptions& options) {
  return fmt::format("{}|{}", snapshot.fingerprint, StableHash(options.Fingerprint()));
}

ModelVersion TrainModel(const storage::TrainingSnapshot& snapshot, const TrainModelOptions& options,
                        const ModelStamp& stamp) {
  try {
    return Train(snapshot, options, stamp);
  } catch (const std::exception& e) {
    // Core reports errors as Status; this is the last line of defence (e.g. bad_alloc).
    return Failed(std::string("internal error: ") + e.what());
  }
}

}  // namespace smiled::server
