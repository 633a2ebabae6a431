// Sampling a calibrated region (DESIGN §11, smiled/region.h): the exact sampler over a
// RegionCover's proposals, the naive reference, and the estimated precision of a region.
// Proposals go in blocks through RegionCover::ProposeMany, so that the σ(x) the boundary
// tests need comes from one matrix triangular solve per block; the points, their order and
// the proposal count are those of one ProposeOne call at a time.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Cholesky>

#include "format.h"
#include "region_internal.h"
#include "sample_result.h"
#include "smiled/region.h"

namespace smiled {

// -------------------------------------------------------------------------------- Sampling

namespace {

std::string RegionText(const RegionCover& cover) {
  const RegionSpec& s = cover.spec();
  std::string t = "level " + std::to_string(s.level) +
                  " with region=" + std::string(RegionKindName(s.kind)) +
                  ", min_confidence=" + FormatRoundTrip(s.min_confidence);
  if (s.kind == RegionKind::kPvl) {
    const PvlParams& p = s.classifier->params();
    t += ", m=" + std::to_string(p.m) + ", r=" + FormatRoundTrip(p.r) +
         ", n=" + std::to_string(p.n) + ", t=" + FormatRoundTrip(p.t);
  }
  return t;
}

SampleResult Finish(const RegionCover& cover, std::vector<double>& pts, std::size_t proposals,
                    SampleTermination termination, std::string message) {
  const auto& clf = cover.spec().classifier;
  return internal::FinishSample(pts, cover.dim(), clf ? &clf->data().scaling() : nullptr, proposals,
                                termination, std::move(message));
}

std::string CapMessage(const RegionCover& cover, std::size_t cap, std::size_t got,
                       std::size_t want) {
  return "attempt cap of " + std::to_string(cap) + " proposals reached with " +
         std::to_string(got) + " of " + std::to_string(want) + " points: the region of " +
         RegionText(cover) + " is empty or very small";
}

// The result of a loop that stopped with `proposals` made and pts.size() / dim() points.
Result<SampleResult> Done(const RegionCover& cover, const SampleOptions& options, std::size_t cap,
                          std::size_t proposals, std::vector<double>& pts) {
  const std::size_t got = pts.size() / static_cast<std::size_t>(cover.dim());
  if (got < options.count) {
    return Finish(cover, pts, proposals, SampleTermination::kAttemptCapReached,
                  CapMessage(cover, cap, got, options.count));
  }
  return Finish(cover, pts, proposals, SampleTermination::kCompleted, {});
}

template <typename Propose>
Result<SampleResult> SampleLoop(const RegionCover& cover, const SampleOptions& options,
                                std::size_t cap, Propose propose) {
  const auto d = static_cast<std::size_t>(cover.dim());
  std::vector<double> pts(options.count * d);
  Rng rng = MakeRng(options.seed, options.stream);
  std::size_t got = 0, proposals = 0;
  while (got < options.count && proposals < cap) {
    ++proposals;
    if (propose(rng, pts.data() + got * d)) ++got;
  }
  pts.resize(got * d);
  return Done(cover, options, cap, proposals, pts);
}

}  // namespace

Result<SampleResult> SampleRegion(const RegionCover& cover, const SampleOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  if (cover.stats().cover.empty) {
    std::vector<double> none;
    if (options.count == 0) return Finish(cover, none, 0, SampleTermination::kCompleted, {});
    return Finish(cover, none, 0, SampleTermination::kEmptyRegion,
                  "empty region: no point of the domain has confidence >= " +
                      FormatRoundTrip(cover.spec().min_confidence) + " for " + RegionText(cover) +
                      "; the best confidence found there is " +
                      FormatRoundTrip(cover.stats().best_confidence));
  }
  const std::size_t cap =
      options.max_attempts != 0 ? options.max_attempts : 1'000'000 + 1000 * options.count;
  // The loop of SampleLoop, a block of proposals at a time. A block is about what the
  // points still missing need at the cover's estimated acceptance (at most kBlock), so a
  // small request does not pay for proposals it never uses; proposals past the last
  // point needed are dropped, so the count is that of the one-at-a-time loop.
  constexpr std::size_t kBlock = 1024;
  const auto d = static_cast<std::size_t>(cover.dim());
  const double estimate = cover.stats().cover.acceptance_estimate;
  const double acceptance = estimate > 0.01 ? estimate : 0.01;  // NaN too
  // The block for the points still missing: never larger than the first one, which sizes
  // the buffers (a request for 10 points does not allocate kBlock proposals).
  const auto block_size = [&](std::size_t got, std::size_t proposals) {
    const double want = std::ceil(1.25 * static_cast<double>(options.count - got) / acceptance);
    return std::min(cap - proposals,
                    static_cast<std::size_t>(std::clamp(want, 1.0, static_cast<double>(kBlock))));
  };
  const std::size_t largest = block_size(0, 0);
  std::vector<double> pts(options.count * d), block(largest * d);
  std::unique_ptr<bool[]> accepted(new bool[largest]);
  Rng rng = MakeRng(options.seed, options.stream);
  std::size_t got = 0, proposals = 0;
  while (got < options.count && proposals < cap) {
    const std::size_t b = block_size(got, proposals);
    cover.ProposeMany(rng, b, block.data(), accepted.get());
    for (std::size_t j = 0; j < b && got < options.count; ++j) {
      ++proposals;
      if (!accepted[j]) continue;
      std::copy(block.begin() + static_cast<std::ptrdiff_t>(j * d),
                block.begin() + static_cast<std::ptrdiff_t>((j + 1) * d),
                pts.begin() + static_cast<std::ptrdiff_t>(got * d));
      ++got;
    }
  }
  pts.resize(got * d);
  return Done(cover, options, cap, proposals, pts);
}

Result<SampleResult> SampleRegionNaive(const RegionCover& cover, const SampleOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  const std::size_t cap =
      options.max_attempts != 0 ? options.max_attempts : 1'000'000 + 10'000 * options.count;
  const int dim = cover.dim();
  Eigen::VectorXd lo(dim), hi(dim);
  const RegionSpec& s = cover.spec();
  if (s.domain_lower.size() > 0) {
    lo = s.domain_lower;
    hi = s.domain_upper;
  } else {
    lo = s.classifier->data().domain_lower();
    hi = s.classifier->data().domain_upper();
  }
  return SampleLoop(cover, options, cap, [&](Rng& rng, double* x) {
    for (int k = 0; k < dim; ++k) x[k] = std::min(lo(k) + (hi(k) - lo(k)) * Uniform01(rng), hi(k));
    return cover.Contains(x);
  });
}

namespace {

// Mean confidence, its se and the variety (§4: mean over features of the unbiased sample
// variance, scaled space) of the rows of `x` with confidences `conf`.
RegionEstimate Summarise(const Eigen::MatrixXd& x, const std::vector<double>& conf) {
  RegionEstimate est;
  est.samples = static_cast<std::size_t>(x.rows());
  if (est.samples < 2) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    est.precision = est.precision_se = est.variety = nan;
    est.samples = 0;
    return est;
  }
  const double n = static_cast<double>(est.samples);
  double sum = 0.0, sum2 = 0.0;
  for (const double c : conf) {
    sum += c;
    sum2 += c * c;
  }
  est.precision = sum / n;
  const double var = std::max(0.0, (sum2 - n * est.precision * est.precision) / (n - 1.0));
  est.precision_se = std::sqrt(var / n);
  const Eigen::RowVectorXd mean = x.colwise().mean();
  est.variety = ((x.rowwise() - mean).array().square().colwise().sum() / (n - 1.0)).mean();
  return est;
}

Status ValidateSamples(std::size_t samples) {
  if (samples < 2 || samples > 10'000'000) {
    return Status::InvalidArgument("samples must be in [2, 1e7]", "samples");
  }
  return Status::Ok();
}

}  // namespace

Result<RegionEstimate> EstimateRegion(const RegionCover& cover, std::size_t samples,
                                      std::uint64_t seed, const std::function<bool()>& cancelled) {
  if (Status s = ValidateSamples(samples); !s.ok()) return Unexpected(s);
  const auto stopped = [&cancelled] { return cancelled && cancelled(); };
  const auto cancelled_status = [] {
    return Unexpected(Status::Unavailable("cancelled: the estimate was not made"));
  };
  if (stopped()) return cancelled_status();
  SampleOptions so;
  so.count = samples;
  so.seed = seed;
  so.max_attempts = kEstimateMaxProposalsPerSample * samples;
  auto drawn = SampleRegion(cover, so);
  if (!drawn) return Unexpected(drawn.error());
  const Eigen::MatrixXd& x = drawn->scaled;
  // The confidence Contains(x, &conf) reports, with μ and σ of all the points from one
  // PredictBatch (BLAS-3) instead of a triangular solve per point.
  const RegionSpec& spec = cover.spec();
  Eigen::VectorXd mu, sd;
  if (!spec.perception->PredictBatch(x, &mu, &sd, cancelled)) return cancelled_status();
  std::vector<double> conf(static_cast<std::size_t>(x.rows()), 0.0);
  Eigen::VectorXd row(cover.dim());
  for (Eigen::Index i = 0; i < x.rows(); ++i) {
    row = x.row(i).transpose();
    if (spec.kind != RegionKind::kPvl || spec.classifier->Predict(row.data())) {
      conf[static_cast<std::size_t>(i)] =
          LevelConfidence(PerceptionPrediction{mu(i), sd(i)}, spec.boundaries, spec.level);
    }
  }
  return Summarise(x, conf);
}

// ----------------------------------------------------------------- ConfidenceShortcut

namespace {

constexpr double kEps = std::numeric_limits<double>::epsilon();

}  // namespace

ConfidenceShortcut::ConfidenceShortcut(std::shared_ptr<const PerceptionModel> model,
                                       std::vector<double> boundaries, int level, int neighbours)
    : model_(std::move(model)),
      boundaries_(std::move(boundaries)),
      level_(level),
      neighbours_(std::clamp(neighbours, 1, model_->size())) {
  const GpHyperparameters& th = model_->hyperparameters();
  const double sf2 = th.signal_sd * th.signal_sd;
  const region_internal::NoiseRange noise = region_internal::DiagonalNoise(*model_);
  const double n = static_cast<double>(model_->size());
  full_sd_margin_ = std::sqrt(region_internal::VarMargin(n, sf2, noise));
  subset_var_margin_ = region_internal::VarMargin(static_cast<double>(neighbours_), sf2, noise);
  mean_margin_ =
      (4.0 * n + 64.0) * kEps * (std::abs(th.mean) + sf2 * model_->alpha().array().abs().sum());
  dist_.resize(static_cast<std::size_t>(model_->size()));
  ks_.resize(neighbours_, neighbours_);
  kx_.resize(neighbours_);
}

double ConfidenceShortcut::SubsetSd(const double* scaled) {
  const PerceptionModel& m = *model_;
  const PerceptionData& data = m.data();
  const GpHyperparameters& th = m.hyperparameters();
  const int n = m.size(), d = m.dim(), k = neighbours_;
  // S: the k nearest faces in ARD distance (squared distances suffice to rank them).
  double x[8];
  for (int c = 0; c < d; ++c) x[c] = scaled[c] / th.length_scales(c);
  for (int i = 0; i < n; ++i) {
    double r2 = 0.0;
    for (int c = 0; c < d; ++c) {
      const double t = data.x(i, c) / th.length_scales(c) - x[c];
      r2 += t * t;
    }
    dist_[static_cast<std::size_t>(i)] = {r2, i};
  }
  std::nth_element(dist_.begin(), dist_.begin() + (k - 1), dist_.end());
  // K_S + diag(s_i² + σ_n²) (lower triangle) and k_S(x), as FactorCovariance builds K_y.
  const double sf2 = th.signal_sd * th.signal_sd, sn2 = th.noise_sd * th.noise_sd;
  std::array<double, 8> xi{}, xj{};
  for (int a = 0; a < k; ++a) {
    const int i = dist_[static_cast<std::size_t>(a)].second;
    for (int c = 0; c < d; ++c) xi[static_cast<std::size_t>(c)] = data.x(i, c);
    kx_(a) = m.KernelOfDistance(std::sqrt(dist_[static_cast<std::size_t>(a)].first));
    ks_(a, a) = sf2 + data.se(i) * data.se(i) + sn2;
    for (int b = a + 1; b < k; ++b) {
      const int j = dist_[static_cast<std::size_t>(b)].second;
      for (int c = 0; c < d; ++c) xj[static_cast<std::size_t>(c)] = data.x(j, c);
      ks_(b, a) = m.KernelOfDistance(m.ArdDistance(xi.data(), xj.data()));
    }
  }
  Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>, Eigen::Lower> llt(ks_);
  if (llt.info() != Eigen::Success) return std::numeric_limits<double>::quiet_NaN();
  ks_.triangularView<Eigen::Lower>().solveInPlace(kx_);  // L_S⁻¹ k_S(x)
  return std::sqrt(std::max(0.0, sf2 - kx_.squaredNorm()));
}

bool ConfidenceShortcut::IsOne(const double* scaled) {
  const double mean = model_->PredictMean(scaled);
  const int levels = static_cast<int>(boundaries_.size()) + 1;
  // μ at least 100 mean margins inside the level (the 1% of the header).
  if (level_ > 0 &&
      !(mean - boundaries_[static_cast<std::size_t>(level_ - 1)] > 100.0 * mean_margin_)) {
    return false;
  }
  if (level_ < levels - 1 &&
      !(boundaries_[static_cast<std::size_t>(level_)] - mean > 100.0 * mean_margin_)) {
    return false;
  }
  const double sd_s = SubsetSd(scaled);
  if (!std::isfinite(sd_s)) return false;
  const double upper = std::sqrt(sd_s * sd_s + subset_var_margin_) + full_sd_margin_;
  return LevelConfidence(PerceptionPrediction{mean, 1.1 * upper}, boundaries_, level_) == 1.0;
}

// ---------------------------------------------------------------- PvlRegionEstimator

PvlRegionEstimator::PvlRegionEstimator(std::shared_ptr<const PerceptionModel> perception,
                                       std::vector<double> boundaries, int level,
                                       std::size_t samples, std::uint64_t seed, CoverOptions cover)
    : perception_(std::move(perception)),
      boundaries_(std::move(boundaries)),
      level_(level),
      samples_(samples),
      seed_(seed),
      cover_(cover) {}

Result<RegionEstimate> PvlRegionEstimator::Next(std::shared_ptr<const PvlClassifier> classifier) {
  if (Status s = ValidateSamples(samples_); !s.ok()) return Unexpected(s);
  if (!perception_ || !classifier) {
    return Unexpected(Status::InvalidArgument("a perception model and a classifier are needed",
                                              perception_ ? "classifier" : "perception"));
  }
  if (level_ < 0 || level_ > static_cast<int>(boundaries_.size())) {
    return Unexpected(Status::InvalidArgument("level out of range", "level"));
  }
  auto cover = PvlCover::Build(*classifier, cover_);
  if (!cover) return Unexpected(cover.error());
  ++calls_;
  if (cover->stats().empty) return Summarise(Eigen::MatrixXd(0, classifier->data().dim()), {});
  SampleOptions so;
  so.count = samples_;
  so.seed = seed_;
  so.stream = calls_;  // independent of every earlier draw, hence of points_
  so.max_attempts = kEstimateMaxProposalsPerSample * samples_;
  auto drawn = SampleExact(*cover, so);
  if (!drawn) return Unexpected(drawn.error());
  const Eigen::MatrixXd& y = drawn->scaled;
  const Eigen::Index rows = y.rows();
  Eigen::MatrixXd x(rows, y.cols());
  std::vector<double> conf(static_cast<std::size_t>(rows), 0.0);
  std::vector<Eigen::Index> fresh;
  Eigen::Index next = 0;  // the next unused row of points_
  Eigen::VectorXd point(y.cols());
  for (Eigen::Index i = 0; i < rows; ++i) {
    point = y.row(i).transpose();
    bool reused = false;
    if (previous_ && previous_->Predict(point)) {
      while (!reused && next < points_.rows()) {
        point = points_.row(next).transpose();
        if (classifier->Predict(point)) {
          x.row(i) = points_.row(next);
          conf[static_cast<std::size_t>(i)] = confidence_[static_cast<std::size_t>(next)];
          reused = true;
        }
        ++next;
      }
    }
    if (!reused) {
      x.row(i) = y.row(i);
      fresh.push_back(i);
    }
  }
  // Fresh points whose confidence is certainly 1.0 skip σ(x) (ConfidenceShortcut); the
  // others get it from one PredictBatch.
  if (!fresh.empty()) {
    if (!shortcut_) shortcut_.emplace(perception_, boundaries_, level_);
    ConfidenceShortcut& shortcut = *shortcut_;
    std::size_t kept = 0;
    for (const Eigen::Index i : fresh) {
      point = x.row(i).transpose();
      if (shortcut.IsOne(point.data())) {
        conf[static_cast<std::size_t>(i)] = 1.0;
        ++skipped_;
      } else {
        fresh[kept++] = i;
      }
    }
    fresh.resize(kept);
  }
  if (!fresh.empty()) {
    Eigen::MatrixXd batch(static_cast<Eigen::Index>(fresh.size()), y.cols());
    for (std::size_t j = 0; j < fresh.size(); ++j) {
      batch.row(static_cast<Eigen::Index>(j)) = x.row(fresh[j]);
    }
    Eigen::VectorXd mu, sd;
    perception_->PredictBatch(batch, &mu, &sd);
    for (std::size_t j = 0; j < fresh.size(); ++j) {
      const auto k = static_cast<Eigen::Index>(j);
      conf[static_cast<std::size_t>(fresh[j])] =
          LevelConfidence(PerceptionPrediction{mu(k), sd(k)}, boundaries_, level_);
    }
    evaluated_ += fresh.size();
  }
  RegionEstimate est = Summarise(x, conf);
  if (est.samples > 0) {
    previous_ = std::move(classifier);
    points_ = std::move(x);
    confidence_ = std::move(conf);
  }
  return est;
}

}  // namespace smiled
