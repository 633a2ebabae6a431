// Exact, fast sampler of a calibrated region (DESIGN §11): a 2^d-tree cover whose cells are
// classified with certified bounds (region_bounds.cpp) and PvlCellTest, plus rejection
// sampling from its in ∪ boundary cells. See smiled/region.h.
#include "smiled/region.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>

#include "format.h"

namespace smiled {

namespace {

using u64 = std::uint64_t;
using u128 = pcg_extras::pcg128_t;

}  // namespace

std::string_view RegionKindName(RegionKind kind) {
  return kind == RegionKind::kPerception ? "perception" : "pvl";
}

std::optional<RegionKind> RegionKindFromName(std::string_view name) {
  if (name == "pvl") return RegionKind::kPvl;
  if (name == "perception") return RegionKind::kPerception;
  return std::nullopt;
}

Status RegionSpec::Validate() const {
  if (!perception) return Status::InvalidArgument("a perception model is required", "perception");
  if (kind == RegionKind::kPvl && !classifier) {
    return Status::InvalidArgument("region pvl needs the level's PVL classifier", "classifier");
  }
  if (classifier && classifier->dim() != perception->dim()) {
    return Status::InvalidArgument("the classifier and the perception model differ in dimension",
                                   "perception");
  }
  for (std::size_t i = 0; i < boundaries.size(); ++i) {
    if (!std::isfinite(boundaries[i]) || (i > 0 && !(boundaries[i - 1] < boundaries[i]))) {
      return Status::InvalidArgument("boundaries must be finite and strictly increasing",
                                     "boundaries");
    }
  }
  if (level < 0 || static_cast<std::size_t>(level) > boundaries.size()) {
    return Status::InvalidArgument("level must be in [0, boundaries.size()]", "level");
  }
  if (kind == RegionKind::kPvl && classifier->level() != level) {
    return Status::InvalidArgument("level must be the classifier's level", "level");
  }
  if (sd_grid && sd_grid->model_ptr() != perception) {
    return Status::InvalidArgument("sd_grid must be a grid of the perception model", "sd_grid");
  }
  if (!(min_confidence >= 0.0 && min_confidence < 1.0)) {
    return Status::InvalidArgument("min_confidence must be in [0, 1)", "min_confidence");
  }
  const bool has_domain = domain_lower.size() > 0 || domain_upper.size() > 0;
  if (!has_domain && !classifier) {
    return Status::InvalidArgument("a domain is required without a classifier", "domain_lower");
  }
  if (has_domain) {
    if (domain_lower.size() != perception->dim()) {
      return Status::InvalidArgument("domain_lower must have one value per feature",
                                     "domain_lower");
    }
    if (domain_upper.size() != perception->dim()) {
      return Status::InvalidArgument("domain_upper must have one value per feature",
                                     "domain_upper");
    }
    if (!domain_lower.allFinite() || !domain_upper.allFinite() ||
        (domain_lower.array() > domain_upper.array()).any()) {
      return Status::InvalidArgument("the domain must be finite with lower <= upper",
                                     "domain_upper");
    }
  }
  return Status::Ok();
}

// ----------------------------------------------------------------------------------- Cover

struct RegionCover::Impl {
  RegionSpec spec;
  RegionStats stats;
  int dim = 0;
  double c = 0.0;
  std::optional<PvlCellTest> pvl;  // kPvl
  PosteriorBoxBounds bounds;
  Eigen::VectorXd lower, upper;  // domain, scaled
  Interval prior_sd;             // [0, σ_f]: contains every computed σ
  // Leaf cells in sampling order (in and boundary).
  std::vector<double> box;  // per cell: lower[dim], upper[dim]
  std::vector<int> depth;   // per cell
  std::vector<int> record;  // per cell: -1 for in, else boundary record index
  struct Boundary {
    int w_in = 0;
    int v_in = 0;
    std::uint32_t begin = 0;  // into `list`
    std::uint32_t end = 0;
    bool pvl_in = false;                     // PVL true on the whole cell (always for kPerception)
    bool conf_in = false;                    // confidence >= c on the whole cell
    bool has_mean = false;                   // `mean` made (for this cell or an ancestor)
    Interval sd;                             // certified σ over the cell
    PosteriorBoxBounds::MeanExpansion mean;  // valid over the cell
    // Final boundary cells: the μ bands of the cell's σ interval, and the remainder of
    // the expansion plus the rounding slack of evaluating it at a point.
    MeanBands bands;
    double reach = 0.0;
  };
  std::vector<Boundary> boundaries;
  std::vector<std::uint32_t> list;
  std::vector<u128> cum_end;
  std::vector<std::uint32_t> guide;
  u128 total = 0;
  u128 guide_step = 1;

  explicit Impl(RegionSpec s) : spec(std::move(s)), bounds(spec.perception) {}

  const PerceptionModel& model() const { return *spec.perception; }

  // The confidence part of the exact test at x, given a certified σ interval containing
  // the σ Predict computes at x: μ first (O(n)), σ only when the interval cannot decide.
  bool ConfidenceTest(const double* x, Interval sd, double* confidence) const {
    const double mu = model().PredictMean(x);
    if (confidence == nullptr) {
      const Interval b = BoundLevelConfidence({mu, mu}, sd, spec.boundaries, spec.level);
      if (b.lo >= c) return true;
      if (b.hi < c) return false;
    }
    const double conf = LevelConfidence(PerceptionPrediction{mu, model().Predict(x).sd},
                                        spec.boundaries, spec.level);
    if (confidence != nullptr) *confidence = conf;
    return c <= 0.0 || conf >= c;
  }

  // A boundary proposal's test as far as it goes without σ(x): 1 accepted, 0 rejected, -1
  // open (then *mu = μ(x), and AcceptWithSd decides). The expansion first (O(d)), then μ(x)
  // (O(n)), each only when the cheaper one leaves the answer open.
  int BoundaryTestWithoutSd(const Boundary& b, const double* x, double* mu) const {
    if (!b.pvl_in && !pvl->Predict(b.w_in, b.v_in, list.data() + b.begin, list.data() + b.end, x)) {
      return 0;
    }
    if (b.conf_in) return 1;
    double mh = b.mean.mean;
    for (int k = 0; k < dim; ++k) mh += b.mean.grad[k] * (x[k] - b.mean.centre[k]);
    const Interval& in = b.bands.in;
    const Interval& out = b.bands.out;
    if (mh - b.reach >= in.lo && mh + b.reach <= in.hi) return 1;
    if (mh + b.reach <= out.lo || mh - b.reach >= out.hi) return 0;
    // The σ grid's interval at x, with the expansion's μ interval, then with μ(x).
    Interval sd = b.sd;
    if (spec.sd_grid) {
      const Interval g = spec.sd_grid->Sd(x);
      sd = {std::max(sd.lo, g.lo), std::min(sd.hi, g.hi)};
      if (sd.lo > sd.hi) sd = g;  // impossible in exact arithmetic
      if (const int t = Decide({mh - b.reach, mh + b.reach}, sd); t >= 0) return t;
    }
    *mu = model().PredictMean(x);
    if (*mu >= in.lo && *mu <= in.hi) return 1;
    if (*mu <= out.lo || *mu >= out.hi) return 0;
    return spec.sd_grid ? Decide({*mu, *mu}, sd) : -1;
  }

  // 1 when confidence ≥ c for every μ in `mean` and σ in `sd`, 0 when for none, else -1.
  int Decide(Interval mean, Interval sd) const {
    const Interval b = BoundLevelConfidence(mean, sd, spec.boundaries, spec.level);
    return b.lo >= c ? 1 : b.hi < c ? 0 : -1;
  }

  bool AcceptWithSd(double mu, double sd) const {
    return LevelConfidence(PerceptionPrediction{mu, sd}, spec.boundaries, spec.level) >= c;
  }

  bool Contains(const double* x, double* confidence) const {
    if (spec.kind == RegionKind::kPvl && !spec.classifier->Predict(x)) return false;
    if (c <= 0.0 && confidence == nullptr) return true;
    return ConfidenceTest(x, prior_sd, confidence);
  }

  std::size_t Pick(Rng& rng) const {
    const u128 v = UniformIndex128(rng, total);
    std::size_t i = guide[static_cast<std::size_t>(v / guide_step)];
    while (cum_end[i] <= v) ++i;
    return i;
  }

  // A uniform point of a cell picked by volume into x; returns the cell's record.
  int Draw(Rng& rng, double* x) const {
    const std::size_t i = Pick(rng);
    const auto d = static_cast<std::size_t>(dim);
    const double* lo = box.data() + 2 * d * i;
    const double* hi = lo + d;
    for (std::size_t k = 0; k < d; ++k) {
      x[k] = std::min(lo[k] + (hi[k] - lo[k]) * Uniform01(rng), hi[k]);
    }
    return record[i];
  }

  bool Propose(Rng& rng, double* x) const {
    const int r = Draw(rng, x);
    if (r < 0) return true;
    double mu = 0.0;
    const int t = BoundaryTestWithoutSd(boundaries[static_cast<std::size_t>(r)], x, &mu);
    return t >= 0 ? t > 0 : AcceptWithSd(mu, model().Predict(x).sd);
  }

  void ProposeMany(Rng& rng, std::size_t count, double* points, bool* accepted) const {
    const auto d = static_cast<std::size_t>(dim);
    std::vector<std::size_t> open;
    std::vector<double> mus;
    for (std::size_t j = 0; j < count; ++j) {
      double* x = points + j * d;
      const int r = Draw(rng, x);
      double mu = 0.0;
      const int t =
          r < 0 ? 1 : BoundaryTestWithoutSd(boundaries[static_cast<std::size_t>(r)], x, &mu);
      accepted[j] = t > 0;
      if (t < 0) {
        open.push_back(j);
        mus.push_back(mu);
      }
    }
    if (open.empty()) return;
    Eigen::MatrixXd q(static_cast<Eigen::Index>(open.size()), dim);
    for (std::size_t k = 0; k < open.size(); ++k) {
      for (std::size_t c2 = 0; c2 < d; ++c2) {
        q(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(c2)) = points[open[k] * d + c2];
      }
    }
    Eigen::VectorXd sd;
    model().PredictBatch(q, nullptr, &sd);
    for (std::size_t k = 0; k < open.size(); ++k) {
      accepted[open[k]] = AcceptWithSd(mus[k], sd(static_cast<Eigen::Index>(k)));
    }
  }
};

namespace {

// The breadth-first build of a RegionCover (one object per build, so that no function is
// long). Cells are dyadic boxes of the domain at integer coordinates.
class CoverBuilder {
 public:
  CoverBuilder(RegionCover::Impl& im, const CoverOptions& options,
               const std::function<bool()>& cancelled)
      : im_(im), opt_(options), cancelled_(cancelled), d_(static_cast<std::size_t>(im.dim)) {
    max_depth_ = std::min(options.max_depth, 124 / std::max(im.dim, 1));
    lo_.resize(d_);
    hi_.resize(d_);
    x_.resize(d_);
  }

  // False when `cancelled` answered true (the cover is then incomplete).
  bool Run();

 private:
  // Whether the build was cancelled (asked per depth, per σ batch and every kCellsPerAsk
  // cells of the loops over cells; sticky).
  static constexpr std::size_t kCellsPerAsk = 1024;
  bool Stopped() {
    if (!stopped_ && cancelled_ && cancelled_()) stopped_ = true;
    return stopped_;
  }

  struct Frontier {
    std::vector<u64> coords;
    std::vector<RegionCover::Impl::Boundary> rec;  // begin/end into `list`
    std::vector<std::uint32_t> list;
    std::size_t size() const { return rec.size(); }
    void clear() {
      coords.clear();
      rec.clear();
      list.clear();
    }
  };

  u128 Weight(int depth) const {
    return u128{1} << (d_ * static_cast<std::size_t>(max_depth_ - depth));
  }
  // A child cell classified up to its σ expansion (Classify), finished in Flush. The cells
  // of one depth are finished in the order they were classified, so the cover is the one a
  // cell-by-cell build gives; only the σ expansions are computed together (SdMany).
  struct Pending {
    RegionCover::Impl::Boundary rec;  // begin/end into scratch_
    Interval mean;                    // μ over the cell (state kWantsSd)
    int state = 0;                    // -1 out, 1 in, 0 undecided, kWantsSd, kFinal
    std::size_t final_cell = 0;       // kFinal: the frontier cell (of cur_) to finalize
  };
  static constexpr int kWantsSd = 2;
  // A frontier cell that becomes a final boundary leaf: queued too, so that the leaves of a
  // depth are emitted in the order of the frontier (that order decides which point a seed
  // gives, so it is the one-cell-at-a-time build's).
  static constexpr int kFinal = 3;

  void CellBox(const u64* c, int depth);
  // Classifies the child box at (c, depth) of a frontier cell `parent` (its crossing list
  // in parent_list) as far as it can without a σ expansion, and queues it for Flush (PVL
  // out: dropped at once).
  void Classify(const u64* c, int depth, const RegionCover::Impl::Boundary& parent,
                const std::vector<std::uint32_t>& parent_list);
  // Confidence state of the box in lo_/hi_ from μ alone: -1 out, 1 in, 0 undecided, or
  // kWantsSd (with *mean set) when a σ expansion is due.
  int ConfidenceFromMean(const Interval& sd, bool pvl_in, RegionCover::Impl::Boundary& rec,
                         Interval* mean);
  int DecideConfidence(const Interval& mean, const Interval& sd, bool pvl_in);
  // The σ expansions of the queued cells (in batches), then each cell in queue order:
  // emitted when in, dropped when out, else appended to next_.
  void Flush(int depth);
  void Finish(Pending& p, const u64* c, int depth, const Interval* around, double sd_centre);
  double Probe(std::size_t i);
  void Finalize(std::size_t i, int depth);
  void Emit(int depth, int record);
  void BuildTables();
  // A cell certainly in: its confidence lower bound is a confidence seen in the region.
  void NoteInConfidence(bool pvl_in, double lo) {
    if (pvl_in) im_.stats.best_confidence = std::max(im_.stats.best_confidence, lo);
  }
  void BestConfidenceOnGrid();

  RegionCover::Impl& im_;
  const CoverOptions& opt_;
  const std::function<bool()>& cancelled_;
  bool stopped_ = false;
  std::size_t d_;
  int max_depth_ = 0;
  std::vector<double> lo_, hi_, x_;
  Frontier cur_, next_;
  std::vector<Pending> pending_;
  std::vector<u64> pending_coords_;
  std::vector<std::uint32_t> scratch_;  // crossing lists of the queued cells
  std::vector<double> sd_boxes_;        // lower, upper corner of each kWantsSd cell
  u128 in_w_ = 0;
  double sd_flops_ = 0.0;  // spent on σ expansions
  // Budget of the σ expansions of one build: ~2.5 k cells at 2,000 faces, unbounded in
  // practice at 64.
  static constexpr double kSdFlops = 2e10;
  double estimate_ = 0.0;
  int depth_ = 0;
};

void CoverBuilder::CellBox(const u64* c, int depth) {
  for (std::size_t k = 0; k < d_; ++k) {
    const auto e = static_cast<Eigen::Index>(k);
    const double w = im_.upper(e) - im_.lower(e);
    lo_[k] = im_.lower(e) + w * std::ldexp(static_cast<double>(c[k]), -depth);
    hi_[k] = c[k] + 1 == (u64{1} << depth)
                 ? im_.upper(e)
                 : im_.lower(e) + w * std::ldexp(static_cast<double>(c[k] + 1), -depth);
  }
}

void CoverBuilder::Emit(int depth, int record) {
  im_.box.insert(im_.box.end(), lo_.begin(), lo_.end());
  im_.box.insert(im_.box.end(), hi_.begin(), hi_.end());
  im_.depth.push_back(depth);
  im_.record.push_back(record);
}

int CoverBuilder::DecideConfidence(const Interval& mean, const Interval& sd, bool pvl_in) {
  const double c = im_.c;
  const Interval b = BoundLevelConfidence(mean, sd, im_.spec.boundaries, im_.spec.level);
  if (b.hi < c) return -1;
  if (b.lo >= c) {
    NoteInConfidence(pvl_in, b.lo);
    return 1;
  }
  return 0;
}

int CoverBuilder::ConfidenceFromMean(const Interval& sd, bool pvl_in,
                                     RegionCover::Impl::Boundary& rec, Interval* mean) {
  const double c = im_.c;
  // 1. The ancestor's expansion of μ and σ interval (free).
  if (rec.has_mean) {
    const Interval inherited = im_.bounds.MeanOver(rec.mean, lo_.data(), hi_.data());
    if (const int s = DecideConfidence(inherited, sd, pvl_in); s != 0) return s;
  }
  // 2. A fresh expansion of μ at this cell's centre (O(n d)).
  rec.mean = im_.bounds.ExpandMean(lo_.data(), hi_.data());
  rec.has_mean = true;
  *mean = im_.bounds.MeanOver(rec.mean, lo_.data(), hi_.data());
  if (const int s = DecideConfidence(*mean, sd, pvl_in); s != 0) return s;
  // 3. σ and its gradient at the centre (O(n²), in Flush): the second-order interval,
  // intersected with the ancestor's. Within a budget of solves (kSdFlops, deterministic:
  // charged here, in classification order), past which cells keep the ancestor's
  // interval: the cover stays exact, only looser.
  // With many faces (an expansion over ~1 M flops), only where it can make the cell "in":
  // μ wholly inside the level (for c ≥ 0.5 a cell whose μ interval leaves the level is
  // never in). With few faces, everywhere: a σ lower bound also proves cells out.
  const auto lv = static_cast<std::size_t>(im_.spec.level);
  const std::vector<double>& bs = im_.spec.boundaries;
  const bool inside = (lv == 0 || mean->lo > bs[lv - 1]) && (lv == bs.size() || mean->hi < bs[lv]);
  const double n = static_cast<double>(im_.model().size());
  if ((c >= 0.5 && !inside && 2.0 * n * n > 1e6) || sd_flops_ + 2.0 * n * n > kSdFlops) {
    return 0;
  }
  sd_flops_ += 2.0 * n * n;
  return kWantsSd;
}

void CoverBuilder::Classify(const u64* c, int depth, const RegionCover::Impl::Boundary& parent,
                            const std::vector<std::uint32_t>& parent_list) {
  CellBox(c, depth);
  Pending p;
  p.rec = parent;
  const std::size_t mark = scratch_.size();
  p.rec.begin = static_cast<std::uint32_t>(mark);
  p.rec.end = p.rec.begin;
  if (!p.rec.pvl_in) {
    const CellState s =
        im_.pvl->Classify(lo_.data(), hi_.data(), parent_list.data() + parent.begin,
                          parent_list.data() + parent.end, &p.rec.w_in, &p.rec.v_in, &scratch_);
    if (s == CellState::kOut) {
      scratch_.resize(mark);
      return;
    }
    p.rec.pvl_in = s == CellState::kIn;
    p.rec.end = static_cast<std::uint32_t>(scratch_.size());
  }
  p.state = p.rec.conf_in ? 1 : ConfidenceFromMean(p.rec.sd, p.rec.pvl_in, p.rec, &p.mean);
  if (p.state == kWantsSd) {
    sd_boxes_.insert(sd_boxes_.end(), lo_.begin(), lo_.end());
    sd_boxes_.insert(sd_boxes_.end(), hi_.begin(), hi_.end());
  }
  pending_.push_back(p);
  pending_coords_.insert(pending_coords_.end(), c, c + d_);
}

void CoverBuilder::Finish(Pending& p, const u64* c, int depth, const Interval* around,
                          double sd_centre) {
  RegionCover::Impl::Boundary& rec = p.rec;
  const std::uint32_t* list = scratch_.data();
  if (p.state == kWantsSd) {
    rec.sd.lo = std::max(rec.sd.lo, around->lo);
    rec.sd.hi = std::min(rec.sd.hi, around->hi);
    if (rec.sd.lo > rec.sd.hi) rec.sd = *around;  // impossible in exact arithmetic
    if (rec.pvl_in ||
        im_.pvl->Predict(rec.w_in, rec.v_in, list + rec.begin, list + rec.end, rec.mean.centre)) {
      im_.stats.best_confidence = std::max(
          im_.stats.best_confidence, LevelConfidence(PerceptionPrediction{rec.mean.mean, sd_centre},
                                                     im_.spec.boundaries, im_.spec.level));
    }
    p.state = DecideConfidence(p.mean, rec.sd, rec.pvl_in);
  }
  if (p.state < 0) return;
  rec.conf_in = p.state > 0;
  if (rec.pvl_in && rec.conf_in) {
    CellBox(c, depth);
    Emit(depth, -1);
    in_w_ += Weight(depth);
    return;
  }
  const auto begin = static_cast<std::uint32_t>(next_.list.size());
  next_.list.insert(next_.list.end(), scratch_.begin() + rec.begin, scratch_.begin() + rec.end);
  rec.begin = begin;
  rec.end = static_cast<std::uint32_t>(next_.list.size());
  next_.coords.insert(next_.coords.end(), c, c + d_);
  next_.rec.push_back(rec);
}

void CoverBuilder::Flush(int depth) {
  // Batches of σ expansions: K_c is n × batch, so the batch bounds the memory (~12 MB at
  // 2,000 faces) while keeping the matrix solve at BLAS-3 speed.
  constexpr std::size_t kSdBatch = 256;
  const std::size_t wants = sd_boxes_.size() / (2 * d_);
  std::vector<Interval> around(wants);
  std::vector<double> centre_sd(wants);
  for (std::size_t start = 0; start < wants; start += kSdBatch) {
    if (Stopped()) return;  // Run returns at once
    const std::size_t b = std::min(kSdBatch, wants - start);
    im_.bounds.SdMany(b, sd_boxes_.data() + 2 * d_ * start, around.data() + start,
                      centre_sd.data() + start);
  }
  std::size_t next_sd = 0;
  for (std::size_t i = 0; i < pending_.size(); ++i) {
    if (i % kCellsPerAsk == kCellsPerAsk - 1 && Stopped()) return;
    Pending& p = pending_[i];
    if (p.state == kFinal) {
      Finalize(p.final_cell, depth - 1);
      continue;
    }
    const bool wants_sd = p.state == kWantsSd;
    Finish(p, pending_coords_.data() + i * d_, depth, wants_sd ? &around[next_sd] : nullptr,
           wants_sd ? centre_sd[next_sd] : 0.0);
    if (wants_sd) ++next_sd;
  }
  pending_.clear();
  pending_coords_.clear();
  scratch_.clear();
  sd_boxes_.clear();
}

// The share of frontier cell i's 2^d child centres that pass the test, with the cell's
// certified σ interval and no σ evaluation (undecided counts ½): a midpoint-rule estimate.
double CoverBuilder::Probe(std::size_t i) {
  const RegionCover::Impl::Boundary& b = cur_.rec[i];
  const std::size_t children = std::size_t{1} << d_;
  double positive = 0.0;
  for (std::size_t ch = 0; ch < children; ++ch) {
    for (std::size_t k = 0; k < d_; ++k) {
      x_[k] = lo_[k] + (hi_[k] - lo_[k]) * (((ch >> k) & 1u) ? 0.75 : 0.25);
    }
    if (!b.pvl_in && !im_.pvl->Predict(b.w_in, b.v_in, cur_.list.data() + b.begin,
                                       cur_.list.data() + b.end, x_.data())) {
      continue;
    }
    if (b.conf_in) {
      positive += 1.0;
      continue;
    }
    const Interval cb = BoundLevelConfidence(im_.bounds.MeanOver(b.mean, x_.data(), x_.data()),
                                             b.sd, im_.spec.boundaries, im_.spec.level);
    positive += cb.lo >= im_.c ? 1.0 : cb.hi < im_.c ? 0.0 : 0.5;
  }
  return positive / static_cast<double>(children);
}

void CoverBuilder::Finalize(std::size_t i, int depth) {
  CellBox(cur_.coords.data() + i * d_, depth);
  RegionCover::Impl::Boundary b = cur_.rec[i];
  const auto begin = static_cast<std::uint32_t>(im_.list.size());
  im_.list.insert(im_.list.end(), cur_.list.begin() + b.begin, cur_.list.begin() + b.end);
  b.begin = begin;
  b.end = static_cast<std::uint32_t>(im_.list.size());
  if (!b.conf_in) {
    b.bands = ConfidenceBands(im_.bounds.MeanOver(b.mean, lo_.data(), hi_.data()), b.sd,
                              im_.spec.boundaries, im_.spec.level, im_.c);
    // |computed μ(x) − (mean + grad·δ)| ≤ remainder, plus the rounding of the O(d) sum.
    double mag = std::abs(b.mean.mean);
    for (std::size_t k = 0; k < d_; ++k) {
      mag +=
          std::abs(b.mean.grad[k]) * std::max(hi_[k] - b.mean.centre[k], b.mean.centre[k] - lo_[k]);
    }
    b.reach = b.mean.remainder + 16.0 * std::numeric_limits<double>::epsilon() * mag;
  }
  Emit(depth, static_cast<int>(im_.boundaries.size()));
  im_.boundaries.push_back(b);
}

bool CoverBuilder::Run() {
  {  // The root: PVL unknown (all voters crossing), σ ∈ [0, σ_f].
    RegionCover::Impl::Boundary root;
    root.pvl_in = im_.spec.kind == RegionKind::kPerception;
    root.conf_in = im_.c <= 0.0;
    root.sd = im_.prior_sd;
    std::vector<std::uint32_t> all;
    if (!root.pvl_in) {
      all.resize(static_cast<std::size_t>(im_.pvl->num_voters()));
      for (std::size_t j = 0; j < all.size(); ++j) all[j] = static_cast<std::uint32_t>(j);
    }
    root.end = static_cast<std::uint32_t>(all.size());
    const std::vector<u64> zero(d_, 0);
    Classify(zero.data(), 0, root, all);
    Flush(0);
    if (Stopped()) return false;
  }
  // Breadth-first refinement, as PvlCover: probe, then stop when the guaranteed bound or
  // the estimate reaches its target (past min_depth), or at the depth / cell limits; cells
  // whose probes all pass (past min_depth) become final boundary leaves.
  const std::size_t children = std::size_t{1} << d_;
  std::vector<double> probes;
  std::vector<u64> child(d_);
  u128 final_w = 0;
  double final_hit = 0.0;
  while (true) {
    std::swap(cur_, next_);
    next_.clear();
    if (cur_.size() == 0) break;
    const u128 w = Weight(depth_);
    probes.assign(cur_.size(), 0.0);
    double hit = final_hit;
    for (std::size_t i = 0; i < cur_.size(); ++i) {
      if (i % kCellsPerAsk == kCellsPerAsk - 1 && Stopped()) return false;
      CellBox(cur_.coords.data() + i * d_, depth_);
      probes[i] = Probe(i);
      hit += static_cast<double>(w) * probes[i];
    }
    const double total_w = static_cast<double>(in_w_) + static_cast<double>(final_w) +
                           static_cast<double>(cur_.size()) * static_cast<double>(w);
    const double bound = static_cast<double>(in_w_) / total_w;
    estimate_ = (static_cast<double>(in_w_) + hit) / total_w;
    std::size_t splits = 0;
    for (double p : probes) splits += (depth_ < opt_.min_depth || p < 1.0) ? 1 : 0;
    const std::size_t leaves = im_.record.size() + (cur_.size() - splits);
    if ((depth_ >= opt_.min_depth &&
         (bound >= opt_.min_acceptance || estimate_ >= opt_.target_acceptance)) ||
        depth_ >= max_depth_ || leaves + splits * children > opt_.max_cells) {
      break;
    }
    for (std::size_t i = 0; i < cur_.size(); ++i) {
      if (i % kCellsPerAsk == kCellsPerAsk - 1 && Stopped()) return false;
      if (depth_ >= opt_.min_depth && probes[i] >= 1.0) {
        Pending final;
        final.state = kFinal;
        final.final_cell = i;
        pending_.push_back(final);
        pending_coords_.insert(pending_coords_.end(), d_, u64{0});
        final_w += w;
        final_hit += static_cast<double>(w);
        continue;
      }
      const u64* c = cur_.coords.data() + i * d_;
      for (std::size_t ch = 0; ch < children; ++ch) {
        for (std::size_t k = 0; k < d_; ++k) child[k] = 2 * c[k] + ((ch >> k) & 1u);
        Classify(child.data(), depth_ + 1, cur_.rec[i], cur_.list);
      }
    }
    Flush(depth_ + 1);
    if (Stopped()) return false;
    ++depth_;
  }
  for (std::size_t i = 0; i < cur_.size(); ++i) Finalize(i, depth_);
  if (cur_.size() == 0 && in_w_ + final_w > 0) {
    estimate_ = (static_cast<double>(in_w_) + final_hit) / static_cast<double>(in_w_ + final_w);
  }
  BuildTables();
  if (im_.stats.cover.empty) BestConfidenceOnGrid();
  return true;
}

void CoverBuilder::BuildTables() {
  const std::size_t cells = im_.record.size();
  im_.cum_end.reserve(cells);
  for (std::size_t i = 0; i < cells; ++i) {
    im_.total += Weight(im_.depth[i]);
    im_.cum_end.push_back(im_.total);
  }
  if (cells > 0) {
    im_.guide_step = (im_.total + cells - 1) / cells;
    im_.guide.resize(cells);
    std::size_t i = 0;
    for (std::size_t j = 0; j < cells; ++j) {
      const u128 start = static_cast<u128>(j) * im_.guide_step;
      while (i + 1 < cells && im_.cum_end[i] <= start) ++i;
      im_.guide[j] = static_cast<std::uint32_t>(i);
    }
  }
  CoverStats& st = im_.stats.cover;
  st.boundary_cells = im_.boundaries.size();
  st.in_cells = cells - st.boundary_cells;
  st.crossing_entries = im_.list.size();
  const double domain_w = std::ldexp(1.0, static_cast<int>(d_) * max_depth_);
  st.in_volume_fraction = static_cast<double>(in_w_) / domain_w;
  st.boundary_volume_fraction = static_cast<double>(im_.total - in_w_) / domain_w;
  st.acceptance_lower_bound =
      im_.total == 0 ? 0.0 : static_cast<double>(in_w_) / static_cast<double>(im_.total);
  st.empty = cells == 0;
  st.acceptance_estimate = st.empty ? 0.0 : std::max(estimate_, st.acceptance_lower_bound);
  st.depth = depth_;
  st.target_met = !st.empty && (st.acceptance_lower_bound >= opt_.min_acceptance ||
                                st.acceptance_estimate >= opt_.target_acceptance);
}

// An empty region's best confidence: also at the nodes of a 5^d grid of the domain (inside
// PVL for kPvl), so the 422 can say how close the level came.
void CoverBuilder::BestConfidenceOnGrid() {
  std::size_t nodes = 1;
  for (std::size_t k = 0; k < d_; ++k) nodes *= 5;
  for (std::size_t g = 0; g < nodes; ++g) {
    std::size_t rest = g;
    for (std::size_t k = 0; k < d_; ++k) {
      const auto e = static_cast<Eigen::Index>(k);
      x_[k] = im_.lower(e) + (im_.upper(e) - im_.lower(e)) * static_cast<double>(rest % 5) / 4.0;
      rest /= 5;
    }
    double conf = 0.0;
    if (im_.spec.kind == RegionKind::kPvl && !im_.spec.classifier->Predict(x_.data())) continue;
    (void)im_.ConfidenceTest(x_.data(), {0.0, 0.0}, &conf);
    im_.stats.best_confidence = std::max(im_.stats.best_confidence, conf);
  }
}

}  // namespace

Result<RegionCover> RegionCover::Build(RegionSpec spec, const CoverOptions& options,
                                       const std::function<bool()>& cancelled) {
  if (Status s = spec.Validate(); !s.ok()) return Unexpected(s);
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  const auto t0 = std::chrono::steady_clock::now();
  auto impl = std::make_shared<Impl>(std::move(spec));
  Impl& im = *impl;
  im.dim = im.spec.perception->dim();
  im.c = im.spec.min_confidence;
  im.prior_sd = {0.0, std::sqrt(im.model().KernelOfDistance(0.0)) * (1.0 + 1e-12)};
  if (im.spec.classifier) im.pvl.emplace(*im.spec.classifier);
  if (im.spec.domain_lower.size() > 0) {
    im.lower = im.spec.domain_lower;
    im.upper = im.spec.domain_upper;
  } else {
    im.lower = im.spec.classifier->data().domain_lower();
    im.upper = im.spec.classifier->data().domain_upper();
  }
  if (!CoverBuilder(im, options, cancelled).Run()) {
    return Unexpected(Status::Unavailable("cancelled: the region cover was not finished"));
  }
  im.stats.cover.build_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return RegionCover(std::move(impl));
}

const RegionSpec& RegionCover::spec() const { return impl_->spec; }
const RegionStats& RegionCover::stats() const { return impl_->stats; }
int RegionCover::dim() const { return impl_->dim; }

bool RegionCover::Contains(const double* scaled, double* confidence) const {
  return impl_->Contains(scaled, confidence);
}

bool RegionCover::ProposeOne(Rng& rng, double* out) const { return impl_->Propose(rng, out); }

void RegionCover::ProposeMany(Rng& rng, std::size_t count, double* points, bool* accepted) const {
  impl_->ProposeMany(rng, count, points, accepted);
}

}  // namespace smiled
