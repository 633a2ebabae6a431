#include "server/simulate/fidelity.h"

#include <cmath>
#include <limits>
#include <map>
#include <utility>

#include <fmt/format.h>

#include "server/simulate/random_survey.h"
#include "smiled/stats.h"

namespace smiled::server::simulate {
namespace {

// DESIGN §4's variety: mean over features of the unbiased sample variance (scaled space).
double Variety(const Model& model, const std::vector<std::array<double, 3>>& points) {
  if (points.size() < 2) return std::numeric_limits<double>::quiet_NaN();
  Eigen::MatrixXd raw(static_cast<Eigen::Index>(points.size()), 3);
  for (std::size_t i = 0; i < points.size(); ++i) {
    for (int j = 0; j < 3; ++j) raw(static_cast<Eigen::Index>(i), j) = points[i][j];
  }
  const Eigen::MatrixXd x = model.scaling().ForwardRows(raw);
  const Eigen::RowVectorXd mean = x.colwise().mean();
  const double n = static_cast<double>(x.rows());
  const Eigen::RowVectorXd var = (x.rowwise() - mean).colwise().squaredNorm() / (n - 1.0);
  return var.mean();
}

SettingFidelity Measure(const Model& model, int level, double lower, double upper,
                        std::string setting, const Calibration& calibration,
                        const FidelityOptions& o) {
  SettingFidelity out;
  out.setting = std::move(setting);
  out.calibration = calibration;
  auto sampled = model.Sample(level, o.samples, o.seed, {}, calibration);
  if (!sampled) {
    out.empty = sampled.error().code() == StatusCode::kFailedPrecondition;
    out.message = sampled.error().message();
    return out;
  }
  std::size_t inside = 0;
  std::size_t inside_h = 0;
  double confidence = 0.0;
  for (std::size_t i = 0; i < sampled->points.size(); ++i) {
    const auto& p = sampled->points[i];
    const FeatureVector x(p[0], p[1], p[2]);
    const double rating = ExpectedRating(x);
    const double h = PerceivedHappiness(x);
    inside += (rating >= lower && rating < upper) ? 1 : 0;
    inside_h += (h >= lower && h < upper) ? 1 : 0;
    if (i < sampled->confidence.size()) confidence += sampled->confidence[i];
  }
  const double n = static_cast<double>(sampled->points.size());
  out.samples = sampled->points.size();
  out.true_precision = static_cast<double>(inside) / n;
  out.true_precision_h = static_cast<double>(inside_h) / n;
  out.mean_confidence = confidence / n;
  out.variety = Variety(model, sampled->points);
  out.acceptance_rate = sampled->acceptance_rate;
  if (sampled->estimate) out.estimate = *sampled->estimate;
  return out;
}

}  // namespace

Status FidelityOptions::Validate() const {
  if (samples < 2 || samples > 1000000) {
    return Status::InvalidArgument("must be in [2, 1e6]", "samples");
  }
  return Calibration{min_confidence, RegionKind::kPvl}.Validate();
}

Result<std::shared_ptr<const Model>> TrainOnSurvey(const SimulatedSurvey& survey,
                                                   const TrainModelOptions& options) {
  auto snapshot = SnapshotOf(survey);
  if (!snapshot) return Unexpected(snapshot.error());
  const ModelVersion v =
      TrainModel(*snapshot, options, ModelStamp{1, "2026-03-02T09:00:00Z", "simulated"});
  if (v.outcome != TrainOutcome::kPublished) {
    return Unexpected(Status::Internal(fmt::format("training on the simulated survey: {}: {}",
                                                   TrainOutcomeName(v.outcome), v.reason)));
  }
  return v.model;
}

Result<FidelityReport> MeasureFidelity(const Model& model, const FidelityOptions& o) {
  if (Status s = o.Validate(); !s.ok()) return Unexpected(s);
  if (!model.perception()) {
    return Unexpected(Status::FailedPrecondition("model version has no perception model: " +
                                                 model.document().perception_note));
  }
  FidelityReport report;
  report.model_version = model.version();
  report.min_confidence = o.min_confidence;
  report.samples = o.samples;
  const std::vector<double>& b = model.boundaries();
  const double inf = std::numeric_limits<double>::infinity();
  for (int level = 0; level < static_cast<int>(model.labels().size()); ++level) {
    LevelFidelity l;
    l.index = level;
    l.label = model.labels()[static_cast<std::size_t>(level)];
    l.lower = level == 0 ? -inf : b[static_cast<std::size_t>(level - 1)];
    l.upper = level < static_cast<int>(b.size()) ? b[static_cast<std::size_t>(level)] : inf;
    l.settings.push_back(
        Measure(model, level, l.lower, l.upper, "report", {0.0, RegionKind::kPvl}, o));
    l.settings.push_back(
        Measure(model, level, l.lower, l.upper, "pvl", {o.min_confidence, RegionKind::kPvl}, o));
    l.settings.push_back(Measure(model, level, l.lower, l.upper, "perception",
                                 {o.min_confidence, RegionKind::kPerception}, o));
    report.levels.push_back(std::move(l));
  }
  return report;
}

std::string RenderFidelity(const FidelityReport& r) {
  std::string out = fmt::format(
      "SIMULATED survey: fidelity of generated smiles against the simulator's truth function\n"
      "model version {}, {} samples per level and setting; report = region=pvl at c=0, "
      "pvl/perception at c={}\n"
      "true_prec: the expected rating (true_h: PerceivedHappiness) is inside the level\n"
      "{:<8} {:<11} {:>6} {:>9} {:>7} {:>9} {:>8} {:>7} {:>8} {:>8}\n",
      r.model_version, r.samples, r.min_confidence, "level", "setting", "c", "true_prec", "true_h",
      "mean_conf", "est_prec", "est_se", "variety", "var/rep");
  for (const LevelFidelity& l : r.levels) {
    const double report_variety = l.settings.empty() ? 0.0 : l.settings.front().variety;
    for (const SettingFidelity& s : l.settings) {
      if (s.samples == 0) {
        out += fmt::format("{:<8} {:<11} {:>6.3f} empty: {}\n", l.label, s.setting,
                           s.calibration.min_confidence, s.message);
        continue;
      }
      out += fmt::format(
          "{:<8} {:<11} {:>6.3f} {:>9.3f} {:>7.3f} {:>9.3f} {:>8.3f} {:>7.4f} {:>8.4f} {:>7.2f}x\n",
          l.label, s.setting, s.calibration.min_confidence, s.true_precision, s.true_precision_h,
          s.mean_confidence, s.estimate.precision, s.estimate.precision_se, s.variety,
          s.variety / report_variety);
    }
  }
  return out;
}

}  // namespace smiled::server::simulate
