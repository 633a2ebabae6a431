// The perception half of Model (server/model/model.h, DESIGN §11): the GP conditioned on the
// persisted θ, calibrated region covers, estimated precision and the per-m estimates of the
// trade-off curve. The PVL half (classifiers, PVL covers, hold-one-out) is model.cpp.
#include <algorithm>
#include <cmath>
#include <limits>
#include <string_view>
#include <utility>

#include <fmt/format.h>

#include "server/model/model.h"

namespace smiled::server {
namespace {

constexpr std::size_t kRegionCacheCapacity = 32;
constexpr std::size_t kEstimateCacheCapacity = 512;
// From this many faces the model keeps a PosteriorSdGrid: one Sd() costs about 9 µs
// (region_bench), an exact σ about n² flops in a batch, so below a few hundred faces the
// exact σ is as cheap and the grid's build (n² per node) would not pay.
constexpr int kSdGridMinFaces = 256;

// The cover of a served region. A cover only decides the speed, never the distribution
// (smiled/region.h), so its size is bounded for the publish and first-request cost: at most
// 2^15 leaf cells (the PVL covers' default is 2^18). Where that stops refinement early, the
// acceptance is lower but the samples stay exact.
CoverOptions ServedRegionCover() {
  CoverOptions options;
  options.max_cells = std::size_t{1} << 15;
  return options;
}

// A cache key that distinguishes every region bit for bit. region = perception ignores the
// PVL parameters (no classifier), so they are left out of its key.
std::string RegionKey(int level, const PvlOptions& o, const Calibration& c) {
  if (c.region == RegionKind::kPerception) {
    return fmt::format("perception|{}|{:a}", level, c.min_confidence);
  }
  return fmt::format("pvl|{}|{}|{}|{}|{:a}|{:a}", level, MKey(o),
                     o.r ? fmt::format("{:a}", *o.r) : "auto", o.n, o.t, c.min_confidence);
}

RegionEstimate EmptyEstimate() {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  RegionEstimate e;
  e.precision = nan;
  e.precision_se = nan;
  e.variety = nan;
  return e;
}

}  // namespace

Status Calibration::Validate() const {
  if (!(min_confidence >= 0.0 && min_confidence < 1.0)) {  // NaN fails too
    return Status::InvalidArgument("must be a number in [0, 1)", "min_confidence");
  }
  return Status::Ok();
}

std::string_view AutoMByName(AutoMBy by) {
  return by == AutoMBy::kEstimated ? "estimated" : "holdout";
}

std::optional<AutoMBy> AutoMByFromName(std::string_view name) {
  if (name == "holdout") return AutoMBy::kHoldout;
  if (name == "estimated") return AutoMBy::kEstimated;
  return std::nullopt;
}

double Model::default_min_confidence() const {
  return doc_.perception ? doc_.perception->min_confidence : 0.0;
}

std::shared_ptr<const LooDiagnostics> Model::LeaveOneOut() const {
  if (!perception_) return nullptr;
  std::lock_guard<std::mutex> lock(loo_mu_);
  if (!loo_) loo_ = std::make_shared<const LooDiagnostics>(*perception_->LeaveOneOut());
  return loo_;
}

PerceptionData PerceptionDataOf(const ModelDocument& doc) {
  const auto rows = static_cast<Eigen::Index>(doc.faces.size());
  Eigen::MatrixXd raw(rows, 3);
  PerceptionData data;
  data.y.resize(rows);
  data.se.resize(rows);
  for (Eigen::Index i = 0; i < rows; ++i) {
    const ModelFace& f = doc.faces[static_cast<std::size_t>(i)];
    for (int j = 0; j < 3; ++j) raw(i, j) = f.features[j];
    data.y(i) = f.mean;
    data.se(i) = f.se;
  }
  data.x = doc.scaling.ForwardRows(raw);
  return data;
}

Result<std::vector<double>> BoundariesOf(const ModelDocument& doc) {
  std::vector<double> bin_min(doc.labels.size(), std::numeric_limits<double>::infinity());
  std::vector<double> bin_max(doc.labels.size(), -std::numeric_limits<double>::infinity());
  for (const ModelFace& f : doc.faces) {
    if (f.bin < 0 || f.bin >= static_cast<int>(doc.labels.size())) continue;
    const auto b = static_cast<std::size_t>(f.bin);
    bin_min[b] = std::min(bin_min[b], f.mean);
    bin_max[b] = std::max(bin_max[b], f.mean);
  }
  return LevelBoundaries(bin_min, bin_max);
}

// DESIGN §11: the GP is conditioned on the persisted θ (no fit here), so every rebuild of a
// version (restart, replica, pinned model_version) is identical.
Status Model::BuildPerception() {
  if (!doc_.perception) return Status::Ok();
  PerceptionData data = PerceptionDataOf(doc_);
  for (Eigen::Index i = 0; i < data.se.size(); ++i) {
    if (!(data.se(i) >= 0.0) || !std::isfinite(data.se(i))) {
      return Status(StatusCode::kDataLoss, "model document: a face without its se",
                    fmt::format("training_set[{}].se", i));
    }
  }
  auto boundaries = BoundariesOf(doc_);
  if (!boundaries) return boundaries.error().WithFieldPrefix("perception");
  auto model = PerceptionModel::Condition(std::move(data), doc_.perception->theta);
  if (!model) {
    return Status(
        StatusCode::kDataLoss,
        "model document: the perception model does not rebuild: " + model.error().message(),
        "perception.hyperparameters");
  }
  boundaries_ = std::move(*boundaries);
  perception_ = std::make_shared<const PerceptionModel>(std::move(*model));
  // The σ grid only pays where the exact σ costs (O(n²) per point); it changes no answer.
  if (perception_->size() >= kSdGridMinFaces && perception_->dim() <= 3) {
    auto grid = PosteriorSdGrid::Build(perception_, data_.domain_lower(), data_.domain_upper(), {},
                                       building_cancelled_);
    if (!grid && grid.error().code() == StatusCode::kUnavailable) return grid.error();
    if (grid) sd_grid_ = std::move(*grid);
  }
  // The default settings' covers, so that no request waits for them.
  const double c = doc_.perception->min_confidence;
  for (int level = 0; level < static_cast<int>(defaults_.size()); ++level) {
    for (const Calibration& cal :
         {Calibration{0.0, RegionKind::kPvl}, Calibration{c, RegionKind::kPvl},
          Calibration{c, RegionKind::kPerception}}) {
      auto cover = BuildRegion(defaults_[static_cast<std::size_t>(level)]->classifier, level, cal,
                               ServedRegionCover());
      if (!cover) return cover.error();
      region_defaults_.emplace(RegionKey(level, doc_.pvl_defaults, cal), std::move(*cover));
    }
  }
  return Status::Ok();
}

Result<PointPerception> Model::Perceive(const double raw[3]) const {
  if (!perception_) {
    return Unexpected(Status::FailedPrecondition(fmt::format(
        "model version {} has no perception model ({})", doc_.version, doc_.perception_note)));
  }
  Eigen::VectorXd x(3);
  for (int j = 0; j < 3; ++j) x(j) = raw[j];
  const Eigen::VectorXd scaled = doc_.scaling.Forward(x);
  PointPerception out;
  out.quality = perception_->Predict(scaled.data());
  for (int level = 0; level <= static_cast<int>(boundaries_.size()); ++level) {
    out.confidence.push_back(LevelConfidence(out.quality, boundaries_, level));
  }
  return out;
}

Result<std::shared_ptr<const RegionCover>> Model::BuildRegion(const PvlClassifier& classifier,
                                                              int level,
                                                              const Calibration& calibration,
                                                              const CoverOptions& options) const {
  RegionSpec spec;
  spec.kind = calibration.region;
  spec.classifier = std::make_shared<const PvlClassifier>(classifier);
  spec.perception = perception_;
  spec.boundaries = boundaries_;
  spec.level = level;
  spec.min_confidence = calibration.min_confidence;
  spec.domain_lower = data_.domain_lower();
  spec.domain_upper = data_.domain_upper();
  spec.sd_grid = sd_grid_;
  auto cover = RegionCover::Build(std::move(spec), options, building_cancelled_);
  if (!cover) return Unexpected(cover.error());
  return std::make_shared<const RegionCover>(std::move(*cover));
}

Result<std::shared_ptr<const RegionCover>> Model::Region(int level, const PvlOverrides& o,
                                                         const Calibration& calibration) const {
  if (!perception_) {
    return Unexpected(Status::FailedPrecondition(fmt::format(
        "model version {} has no perception model ({})", doc_.version, doc_.perception_note)));
  }
  if (Status s = calibration.Validate(); !s.ok()) return Unexpected(s);
  auto runtime = Runtime(level, o);
  if (!runtime) return Unexpected(runtime.error());
  auto options = Resolve(o);
  if (!options) return Unexpected(options.error());
  const std::string key = RegionKey(level, *options, calibration);
  if (auto it = region_defaults_.find(key); it != region_defaults_.end()) return it->second;
  {
    std::lock_guard lock(cache_mu_);
    for (auto it = region_cache_.begin(); it != region_cache_.end(); ++it) {
      if (it->first == key) {
        region_cache_.splice(region_cache_.begin(), region_cache_, it);
        return it->second;
      }
    }
  }
  // Built outside the lock: two threads may build the same entry; both are identical.
  auto cover = BuildRegion((*runtime)->classifier, level, calibration, ServedRegionCover());
  if (!cover) return Unexpected(cover.error());
  std::lock_guard lock(cache_mu_);
  region_cache_.emplace_front(key, *cover);
  if (region_cache_.size() > kRegionCacheCapacity) region_cache_.pop_back();
  return *cover;
}

Result<RegionEstimate> Model::Estimate(int level, const PvlOverrides& overrides,
                                       const Calibration& calibration) const {
  auto cover = Region(level, overrides, calibration);
  if (!cover) return Unexpected(cover.error());
  auto options = Resolve(overrides);
  if (!options) return Unexpected(options.error());
  const std::string key = RegionKey(level, *options, calibration);
  {
    std::lock_guard lock(cache_mu_);
    if (auto it = estimate_cache_.find(key); it != estimate_cache_.end()) return it->second;
  }
  RegionEstimate estimate = EmptyEstimate();
  if (!(*cover)->stats().cover.empty) {
    auto e = EstimateRegion(**cover, kEstimateSamples, kEstimateSeed, building_cancelled_);
    if (!e) return Unexpected(e.error());
    estimate = *e;
  }
  std::lock_guard lock(cache_mu_);
  if (estimate_cache_.size() >= kEstimateCacheCapacity) estimate_cache_.clear();
  estimate_cache_.emplace(key, estimate);
  return estimate;
}

Result<double> Model::BestConfidence(int level, const PvlOverrides& overrides,
                                     const Calibration& calibration) const {
  auto cover = Region(level, overrides, calibration);
  if (!cover) return Unexpected(cover.error());
  return (*cover)->stats().best_confidence;
}

Result<PerceptionLevelReport> Model::DefaultReport(int level) const {
  const double c = default_min_confidence();
  PerceptionLevelReport out;
  auto report = Estimate(level, {}, {0.0, RegionKind::kPvl});
  if (!report) return Unexpected(report.error());
  auto pvl = Estimate(level, {}, {c, RegionKind::kPvl});
  if (!pvl) return Unexpected(pvl.error());
  auto perception = Estimate(level, {}, {c, RegionKind::kPerception});
  if (!perception) return Unexpected(perception.error());
  auto best_pvl = BestConfidence(level, {}, {c, RegionKind::kPvl});
  if (!best_pvl) return Unexpected(best_pvl.error());
  auto best_perception = BestConfidence(level, {}, {c, RegionKind::kPerception});
  if (!best_perception) return Unexpected(best_perception.error());
  out.report = *report;
  out.pvl = *pvl;
  out.perception = *perception;
  out.best_confidence_pvl = *best_pvl;
  out.best_confidence_perception = *best_perception;
  return out;
}

Status Model::FillPerception(const PvlOverrides& overrides, SmilesResult* out) const {
  out->confidence.clear();
  out->quality.clear();
  for (const auto& p : out->points) {
    auto perceived = Perceive(p.data());
    if (!perceived) return perceived.error();
    out->quality.push_back(perceived->quality);
    out->confidence.push_back(perceived->confidence[static_cast<std::size_t>(out->level)]);
  }
  auto estimate = Estimate(out->level, overrides, out->calibration);
  if (!estimate) return estimate.error();
  out->estimate = *estimate;
  return Status::Ok();
}

Result<SmilesResult> Model::SampleCalibrated(int level, std::size_t count, std::uint64_t seed,
                                             const PvlOverrides& overrides,
                                             SmilesResult out) const {
  auto cover = Region(level, overrides, out.calibration);
  if (!cover) return Unexpected(cover.error());
  // `what` is "empty" when the cover proves it, or "too small to sample" when the sampler's
  // attempt cap is reached first: both are properties of the data and c, not outages, so
  // both are the 422 empty-region (never a 503 that invites a retry of a deterministic
  // failure). The best confidence is printed in full, so that it visibly differs from c.
  const auto empty = [&](std::string_view what) {
    const PvlParams& p = out.params;
    return Status::FailedPrecondition(fmt::format(
        "the region={} of level {} is {} at min_confidence={}: the best confidence there "
        "is {}{}; try a smaller min_confidence{}",
        RegionKindName(out.calibration.region), out.label, what, out.calibration.min_confidence,
        (*cover)->stats().best_confidence,
        out.calibration.region == RegionKind::kPvl
            ? fmt::format(" (PVL m={}, r={}, n={}, t={})", p.m, p.r, p.n, p.t)
            : "",
        out.calibration.region == RegionKind::kPvl ? " or region=perception" : ""));
  };
  if ((*cover)->stats().cover.empty) return Unexpected(empty("empty"));
  SampleOptions options;
  options.count = count;
  options.seed = seed;
  auto sampled = SampleRegion(**cover, options);
  if (!sampled) return Unexpected(sampled.error());
  if (sampled->termination == SampleTermination::kEmptyRegion) {
    return Unexpected(empty("empty"));
  }
  if (sampled->termination != SampleTermination::kCompleted) {
    return Unexpected(empty("too small to sample"));
  }
  out.points.reserve(static_cast<std::size_t>(sampled->points.rows()));
  for (Eigen::Index i = 0; i < sampled->points.rows(); ++i) {
    out.points.push_back({sampled->points(i, 0), sampled->points(i, 1), sampled->points(i, 2)});
  }
  out.acceptance_rate = sampled->acceptance_rate;
  out.proposals = sampled->proposals;
  if (Status s = FillPerception(overrides, &out); !s.ok()) return Unexpected(s);
  return out;
}

// DESIGN §11: per m, region = pvl at c = 0 of the full-data classifier at that m, estimated
// from kTradeoffEstimateSamples points. The m go up the curve through one
// PvlRegionEstimator (smiled/region.h), which draws each m's points on the PVL cover and
// evaluates the posterior only at those not already known from the m before: the regions
// are nested in m, so a curve of 100 m costs a few times one estimate's 500 posterior
// evaluations, not 100 times (issue 19 §3).
std::vector<RegionEstimate> Model::EstimateCurve(int level, const PvlOverrides& overrides,
                                                 const TradeoffResult& curve) const {
  std::vector<RegionEstimate> out;
  auto options = Resolve(overrides);
  if (!options) return std::vector<RegionEstimate>(curve.curve.size(), EmptyEstimate());
  options->r = curve.params.r;  // r = auto, as the hold-one-out computation resolved it
  out.reserve(curve.curve.size());
  PvlRegionEstimator chain(perception_, boundaries_, level, kTradeoffEstimateSamples, kEstimateSeed,
                           TradeoffOptions::FoldCover());
  for (const TradeoffPoint& point : curve.curve) {
    if (stopping_.load() || TradeoffsCancelled()) break;  // ComputeCurve reports it
    options->m = point.m;
    auto classifier = PvlClassifier::Train(data_, level, *options);
    auto e = classifier ? chain.Next(std::make_shared<const PvlClassifier>(std::move(*classifier)))
                        : Result<RegionEstimate>(Unexpected(classifier.error()));
    out.push_back(e ? *e : EmptyEstimate());
  }
  return out;
}

void Model::ChooseEstimatedM(double precision_floor, ModelTradeoff* curve) {
  curve->auto_m_estimated.reset();
  curve->estimated_message.clear();
  const auto& points = curve->holdout.curve;
  double best = -1.0;
  for (std::size_t i = 0; i < points.size() && i < curve->estimated.size(); ++i) {
    const RegionEstimate& e = curve->estimated[i];
    if (e.samples == 0 || !(e.precision >= precision_floor) || !std::isfinite(e.variety)) continue;
    if (e.variety > best) {  // strict: ties go to the smaller m
      best = e.variety;
      curve->auto_m_estimated = points[i].m;
    }
  }
  if (!curve->auto_m_estimated) {
    curve->estimated_message = fmt::format("no m in {}..{} reaches estimated precision {}",
                                           points.empty() ? 0 : points.front().m,
                                           points.empty() ? 0 : points.back().m, precision_floor);
  }
}

}  // namespace smiled::server
