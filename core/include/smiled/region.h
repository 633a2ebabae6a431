// smiled/region.h — exact, fast sampling of a calibrated region (DESIGN §11, beyond the
// report): the points of the domain where the perception model is confident enough that a
// face is at the requested level, optionally intersected with the level's PVL region.
//
//   region = pvl:        { x in domain : PVL(x) ∧ confidence(x, level) ≥ c }
//   region = perception: { x in domain : confidence(x, level) ≥ c }
//
// confidence is LevelConfidence(model.Predict(x), boundaries, level) of smiled/perception.h.
// The sampler follows §4's rule: accepted points are exactly uniform over the region (the
// distribution of naive box rejection of the same region), deterministic per seed. As in
// smiled/sampler.h, a cover of the domain is built once whose cells are classified
// conservatively (certified bounds of μ and σ over each cell: "in" only when every point of
// the cell is in the region, "out" only when none is), and proposals come from the in and
// boundary cells by volume; boundary proposals get the exact point test. The cover only
// decides the speed; the acceptance target is ≥ 0.5 for both regions.
//
// Certified bounds (region_bounds.cpp; each step is proved there). Over a box B with centre
// c, δ = x − c and r = the ARD length of δ (at most h, B's ARD half-diagonal):
//   * μ: μ − μ0 = g = Σ α_i k(·, x_i) lies in the kernel's RKHS H with ‖g‖² = αᵀKα, and
//     k is twice differentiable, so with the exact gradient ∇μ(c) (O(n d)),
//       μ(x) = μ(c) + ∇μ(c)·δ + ⟨g, k_x − k_c − δ·∇k_c⟩_H,
//     |remainder| ≤ ‖g‖_H N(r), N(r)² = σ_f² (2 − 2φ(r) + (5/3) r² + 2 r φ'(r)) (≈ 6 r⁴ σ_f²:
//     second order). Intersected with the first-order |μ(x) − μ(c)| ≤ ‖g‖_H ρ(r),
//     ρ² = 2(σ_f² − k(r)) ≤ (5/3) σ_f² r².
//   * σ: σ(x) = ‖e(x)‖, e(x) = (I − P) f(x) the residual of f(x) after the orthogonal
//     projection P on the observations. e(x) = e(c) + (I − P)∇f(c)·δ + (I − P)R with
//     ‖R‖ = N(r), so σ(x) lies within N(r) of √(σ²(c) + ∇σ²(c)·δ + δᵀΣ∇δ), Σ∇ the posterior
//     covariance of ∇f(c), between 0 and the prior's (5/3) σ_f² I (ARD units). σ²(c) and
//     ∇σ²(c) cost two triangular solves (O(n²)), only for the cells that the μ interval and
//     the parent's σ interval cannot decide. Also |σ(x) − σ(c)| ≤ ρ(r) (I − P is a
//     contraction); the tighter of the two is kept.
//   * confidence over μ ∈ [μlo, μhi], σ ∈ [σlo, σhi]: for fixed σ it is unimodal in μ
//     (peak at the level's midpoint); for fixed μ it is decreasing in σ when μ is inside the
//     level and unimodal (rising, then falling) when it is outside. So the minimum is at a
//     corner of the rectangle, and the maximum at μ* = the point of [μlo, μhi] nearest the
//     midpoint, at σlo (μ* inside) or at the stationary σ* clamped to [σlo, σhi] (outside).
//     For c ≥ 0.5 a cell whose μ interval misses the level is therefore out whatever σ is.
//   * every bound is widened by a rounding margin (standard backward-error bounds of the
//     sums and of the triangular solve, scaled by the conditioning of K_y), so it holds for
//     the computed μ, σ and confidence that Contains() compares with c.
// Cost. The build spends O(n d) per cell on μ expansions and O(n²) per σ expansion, within
// a deterministic budget (2e10 flops; with 2 n² > 1e6 only cells whose μ interval lies
// inside the level get one), so it always ends; past the budget cells keep their
// ancestor's σ interval (still certified, only looser). Each final boundary cell stores
// its μ expansion and the μ bands of its σ interval (ConfidenceBands below), so most
// boundary proposals are decided in O(d) without evaluating the GP.
// Measured (region_bench, one core): 64 faces 2.6–4.3 M accepted samples/s, builds 10–600 ms;
// 2,000 faces, level 1, c = 0.9: 2.2 k/s (pvl), 1.6 k/s (perception), builds 8–12 s (σ of
// open proposals and of cells in batched matrix solves). There half of the proposals
// needed σ(x); with a PosteriorSdGrid (RegionSpec::sd_grid, below) boundary proposals get a
// certified σ interval in O(1) first, and levels 1 and 2 sample at 10–19 k/s: better, but
// still short of the 100 k/s goal, the proposals the grid leaves open costing most.
//
// A cell is in iff PVL is constant true on it (kPvl only; PvlCellTest of smiled/sampler.h)
// and confidence ≥ c is certain; out iff either is certainly false; else boundary. In a
// boundary proposal the exact test runs cheapest first: PVL on the cell's crossing spheres,
// then (with a grid) the grid's σ interval at x with the expansion's μ interval, then μ(x)
// (O(n)) with the σ interval, and σ(x) (O(n²)) only when still undecided.
//
// c = 0 with region = pvl is the report's region, but callers that need today's exact
// points for c = 0 use PvlCover/SampleExact directly (this cover's proposals differ).
//
// Thread-safety: RegionCover is immutable; sampling is reentrant (each call owns its Rng).
#ifndef SMILED_REGION_H_
#define SMILED_REGION_H_

#include <functional>
#include <memory>
#include <optional>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "smiled/perception.h"
#include "smiled/pvl.h"
#include "smiled/sampler.h"
#include "smiled/status.h"

namespace smiled {

enum class RegionKind { kPvl, kPerception };
std::string_view RegionKindName(RegionKind kind);                     // "pvl", "perception"
std::optional<RegionKind> RegionKindFromName(std::string_view name);  // nullopt if unknown

// ------------------------------------------------------------------ certified bounds

struct Interval {
  double lo = 0.0;
  double hi = 0.0;
};

// Certified bounds of the posterior mean and sd of `model` over axis-aligned boxes of scaled
// space (see the header comment); every value Predict / PredictMean computes at a point of
// the box lies in the interval. Immutable after construction (O(n²) then: αᵀKα).
class PosteriorBoxBounds {
 public:
  explicit PosteriorBoxBounds(std::shared_ptr<const PerceptionModel> model);

  // The second-order expansion of μ made over a box: every computed μ(x), x in the box (or
  // in any sub-box of it), lies within `remainder` of mean + grad·(x − centre), and within
  // `radius` of mean.
  struct MeanExpansion {
    double centre[8] = {0};
    double mean = 0.0;
    double grad[8] = {0};
    double remainder = 0.0;
    double radius = 0.0;
  };
  // The expansion over [lo, hi] (dim() doubles each): O(n d).
  MeanExpansion ExpandMean(const double* lo, const double* hi) const;
  // μ over [lo, hi], a sub-box of the expansion's box: O(d).
  Interval MeanOver(const MeanExpansion& e, const double* lo, const double* hi) const;
  // μ over [lo, hi]: MeanOver(ExpandMean(lo, hi), lo, hi).
  Interval Mean(const double* lo, const double* hi) const;
  // σ over [lo, hi] given sd_centre = Predict(centre).sd at the box centre, first order
  // (the Lipschitz bound alone): O(d).
  Interval SdAround(double sd_centre, const double* lo, const double* hi) const;
  // σ over [lo, hi], second order: O(n²). *sd_centre (if not null) receives σ at the centre.
  Interval Sd(const double* lo, const double* hi, double* sd_centre = nullptr) const;
  // Sd over `count` boxes at once: box j is boxes[2 dim() j ..] (its lower corner, then its
  // upper corner); writes out[j] and, when not null, sd_centre[j]. The same bound as Sd
  // per box, with one matrix triangular solve for all the centres (several times faster
  // per box than `count` calls of Sd at many faces). Allocates O(n · count).
  void SdMany(std::size_t count, const double* boxes, Interval* out,
              double* sd_centre = nullptr) const;
  // ‖μ − μ0‖ in the kernel's RKHS (with its rounding margin).
  double mean_rkhs_norm() const { return rkhs_norm_; }
  const PerceptionModel& model() const { return *model_; }

 private:
  double HalfDiagonal(const double* lo, const double* hi, double* centre) const;
  // Σ_k |v_k| (hi_k − lo_k)/2 for a gradient v in scaled units: max of |v·δ| over the box.
  double LinearSpan(const double* grad, const double* lo, const double* hi) const;
  std::shared_ptr<const PerceptionModel> model_;
  int n_ = 0, dim_ = 0;
  std::vector<double> points_;      // row-major, divided by the length scales
  std::vector<double> inv_length_;  // 1 / ℓ_k
  double signal_var_ = 1.0;         // σ_f²
  double rkhs_norm_ = 0.0;
  double mean_margin_ = 0.0;  // rounding margin of a computed μ
  double var_margin_ = 0.0;   // rounding margin of a computed σ²
  double solve_rel_ = 0.0;    // relative rounding error of a triangular solve
};

// Certified bounds of confidence(x, level) (eq. conf of perception.h) over every (μ, σ) in
// mean × sd, widened by 1e-12 for the rounding of Φ; clamped to [0, 1].
Interval BoundLevelConfidence(Interval mean, Interval sd, const std::vector<double>& boundaries,
                              int level);

// For σ in `sd` and μ in `range`: μ in [in.lo, in.hi] certainly has confidence ≥ c (every σ),
// and μ ≤ out.lo or μ ≥ out.hi certainly has confidence < c (every σ); μ between is
// undecided. in.lo > in.hi when no μ of the range is certainly in. Found by bisection (the
// sets are intervals: for each σ, {μ : confidence ≥ c} is an interval around the level's
// midpoint), with each end verified by BoundLevelConfidence.
struct MeanBands {
  Interval in;
  Interval out;
};
MeanBands ConfidenceBands(Interval range, Interval sd, const std::vector<double>& boundaries,
                          int level, double c);

// ------------------------------------------------------------ σ at a point, from a grid

// Certified bounds of the σ(x) that Predict / PredictBatch compute, at a point, in O(M²)
// (M = 4^d stencil nodes, 64 in 3-D) where those cost O(n²): what decides most boundary
// proposals at many faces without the exact σ (at 2,000 faces a boundary proposal needed
// σ(x) half of the time, the cover's σ intervals being too wide there).
//
//   A grid Z over the domain with steps h_k ≤ s ℓ_k (ARD step ≤ s). For x in the grid
//   cell of lower corner index i, the stencil S(x) is the nodes i − 1 .. i + 2 per axis.
//   For ANY coefficients c,
//       f(x) = Σ_j c_j f(z_j) + R_c(x),   ‖R_c‖² = σ_f² − 2 cᵀk_S(x) + cᵀK_SS c,
//   the prior variance of the remainder (k_S(x): the kernel between x and the stencil).
//   With e(·) = (I − P) f(·), the residual after the orthogonal projection P on the
//   observations (as in the σ bound above), σ(x) = ‖e(x)‖ and
//       e(x) = Σ_j c_j e(z_j) + (I − P) R_c(x),
//   so, I − P being a contraction, |σ(x) − √(cᵀGc)| ≤ ‖R_c‖, where G_jl = Cov(e(z_j), e(z_l))
//   = k(z_j, z_l) − v_jᵀv_l (v_j = L⁻¹ k(z_j)) is the posterior covariance of f at the
//   stencil, from a table made once per model. c = K_SS⁻¹ k_S(x) (the prior's best linear
//   predictor; one K_SS for every cell, the grid being regular) makes ‖R_c‖ small: at most
//   about 0.014 σ_f at s = 0.2 for the Matérn 5/2 (measured over random x of a cell).
// Rounding: the table's entries are within the margin of a computed σ² (PosteriorBoxBounds,
// 8 n ε cond(L) σ_f²; the same analysis holds for v_jᵀv_l) of the exact covariances, so the
// computed cᵀGc is within ‖c‖₁² (twice that margin + 4(M + 2) ε σ_f²) of the exact one;
// ‖R_c‖² as computed is within (4M + 256) ε σ_f² (1 + ‖c‖₁)² (kernel values to ~20 ulps,
// the nodes' coordinates to a few, the sums' rounding); and the computed σ of Predict is
// within its own margin of the exact σ. Sd() widens by all of these.
// Cost: n² + (2·4 − 1)^d n flops per node to build (the triangular solves in slabs of the
// first axis, BLAS-3), (2·4 − 1)^d doubles per node kept. Measured (region_bench, one
// core, a shared machine): at 2,000 faces, ℓ = 0.3, s = 0.2: 8,000 nodes, 22 MB, built in
// 3.6 s; one Sd() 9.3 µs (an exact σ there is an O(n²) solve that reads all of L).
struct SdGridOptions {
  double spacing = 0.2;          // s, the largest step in ARD units (in (0, 10])
  std::size_t max_nodes = 8192;  // s grows until the grid has at most this many nodes
  Status Validate() const;       // InvalidArgument naming "spacing" or "max_nodes"
};

class PosteriorSdGrid {
 public:
  // The grid over the box [lower, upper] (scaled space) for `model`. Errors:
  // InvalidArgument (options; "dim" when the model has more than 3 features; "domain");
  // FailedPrecondition when K_SS does not factor; Unavailable ("cancelled") when
  // `cancelled` answered true (asked before each slab of nodes).
  static Result<std::shared_ptr<const PosteriorSdGrid>> Build(
      std::shared_ptr<const PerceptionModel> model, const Eigen::VectorXd& lower,
      const Eigen::VectorXd& upper, const SdGridOptions& options = {},
      const std::function<bool()>& cancelled = nullptr);

  // An interval containing the σ that Predict and PredictBatch compute at `scaled` (dim()
  // doubles); [0, σ_f] outside the grid's box. O(M²), thread-safe, no allocation.
  Interval Sd(const double* scaled) const;

  const PerceptionModel& model() const;
  const std::shared_ptr<const PerceptionModel>& model_ptr() const;
  std::size_t nodes() const;
  double spacing() const;  // the largest ARD step used
  double build_seconds() const;
  std::size_t bytes() const;  // heap bytes of the table

  struct Impl;

 private:
  explicit PosteriorSdGrid(std::unique_ptr<const Impl> impl);
  std::shared_ptr<const Impl> impl_;
};

// -------------------------------------------------------------------------- region

struct RegionSpec {
  RegionKind kind = RegionKind::kPvl;
  // The level's PVL classifier (required for kPvl, ignored for kPerception). Its data's
  // domain is the sampling domain for both kinds.
  std::shared_ptr<const PvlClassifier> classifier;
  std::shared_ptr<const PerceptionModel> perception;  // required
  std::vector<double> boundaries;                     // LevelBoundaries()
  int level = 0;                                      // in [0, boundaries.size()]
  double min_confidence = 0.9;                        // c, in [0, 1)
  // The sampling domain in scaled space (both kinds). Empty = the classifier's data's
  // domain; required when there is no classifier. Without a classifier there is no
  // Scaling either, so SampleResult::points are then the scaled points.
  Eigen::VectorXd domain_lower;
  Eigen::VectorXd domain_upper;
  // Optional: σ bounds at points for the boundary proposals (a grid of `perception`, over
  // the sampling domain or more). It changes only the speed: the points and verdicts are
  // the ones without it.
  std::shared_ptr<const PosteriorSdGrid> sd_grid;

  // InvalidArgument naming the field ("min_confidence", "level", "classifier", ...).
  Status Validate() const;
};

// What a build produced (the CoverStats fields mean the same as in smiled/sampler.h).
struct RegionStats {
  CoverStats cover;
  // The largest confidence seen at any probe point during the build (cell centres and
  // probes), inside the PVL region for kPvl: what an empty region's 422 reports.
  double best_confidence = 0.0;
};

class RegionCover {
 public:
  // Errors: RegionSpec::Validate, CoverOptions::Validate; Unavailable ("cancelled") when
  // `cancelled` answered true. It is asked at each depth, before each batch of σ expansions
  // and every 1,024 cells of the loops over cells, so a shutdown need not wait for a build
  // of several seconds at 2,000 faces. Empty = never cancelled.
  static Result<RegionCover> Build(RegionSpec spec, const CoverOptions& options = {},
                                   const std::function<bool()>& cancelled = nullptr);

  const RegionSpec& spec() const;
  const RegionStats& stats() const;
  int dim() const;
  // The exact membership test at a scaled point; `confidence`, when not null, receives
  // confidence(x, level) (computed whenever PVL(x) holds or kind is kPerception).
  bool Contains(const double* scaled, double* confidence = nullptr) const;
  // One proposal from the in ∪ boundary cells into `out` (dim() doubles, scaled); true
  // iff accepted. Precondition: !stats().cover.empty.
  bool ProposeOne(Rng& rng, double* out) const;
  // `count` proposals, the ones `count` calls of ProposeOne would make from the same rng
  // state, into points (count × dim() doubles, row-major), with accepted[i] = whether
  // proposal i is accepted. The proposals whose test needs σ(x) get it from one batch of
  // PredictBatch (BLAS-3) instead of one triangular solve each. Precondition as ProposeOne.
  void ProposeMany(Rng& rng, std::size_t count, double* points, bool* accepted) const;

  struct Impl;

 private:
  explicit RegionCover(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}
  std::shared_ptr<const Impl> impl_;
};

// Exact sampler over the region; SampleResult as in smiled/sampler.h (kEmptyRegion when the
// cover proves the region empty, with the level, c and best_confidence in the message).
Result<SampleResult> SampleRegion(const RegionCover& cover, const SampleOptions& options);

// The reference: uniform proposals in the domain, kept iff Contains(). Tests only.
Result<SampleResult> SampleRegionNaive(const RegionCover& cover, const SampleOptions& options);

// -------------------------------------------------------- confidence certainly 1

// Decides, without σ(x) (an O(n²) solve), points where the full computation of
// confidence(x, level) (LevelConfidence of Predict or PredictBatch) certainly gives 1.0.
//
//   σ_S(x): the posterior sd of f(x) given only the observations of S, the `neighbours`
//   faces nearest to x in ARD distance, with K_S + diag(s_i² + σ_n²) exactly as K_y's
//   rows and columns of S (perception.h). Conditioning a Gaussian on fewer observations
//   never lowers its variance (σ²(x) = min over linear predictors of the error; those
//   using only S are a subset), so σ_S(x) ≥ σ(x). Cost O(n d + |S|³).
//   Rounding: a computed σ² is within m = max(1e-12, 8 n ε cond(L)) σ_f² of the exact one
//   (the margin of PosteriorBoxBounds, cond(L) ≤ √((n σ_f² + max D) / min D), D the
//   diagonal noise terms), for the full model (n faces) and for S (|S|). So the computed
//   full σ_c ≤ U = √(σ_S,c² + m_S) + √m_n.
//   Decision: IsOne(x) iff LevelConfidence(μ(x), 1.1 U) == 1.0 in double, μ(x) from
//   PredictMean. In double that needs both tails 0.5 erfc(z/√2) below 2⁻⁵⁴, i.e. every
//   finite z = |b − μ| / (1.1 U) ≥ 8.29. Since confidence is decreasing in σ when μ is in
//   the level (region.h above; μ is in it, or the value would be ≤ 0.5), at σ_c ≤ U the
//   z-values are ≥ 1.1 · 8.29 = 9.1 (Φ(−9.1) ≈ 5e-20), so the true confidence is
//   ≥ 1 − 1e-19 and the full computation returns 1.0 too: its μ differs from PredictMean's
//   by rounding (≤ ~(4n + 64) ε (|μ0| + σ_f² Σ|α|)), far inside the 9% of |b − μ| that the
//   z-values can lose from 9.1 to 8.29; IsOne also requires that margin ≤ 1% of |b − μ|.
// Not thread-safe (its buffers are reused between calls); one per thread or per call.
class ConfidenceShortcut {
 public:
  ConfidenceShortcut(std::shared_ptr<const PerceptionModel> model, std::vector<double> boundaries,
                     int level, int neighbours = 32);
  // True only when the full computation's confidence(x, level) is 1.0 (see above).
  bool IsOne(const double* scaled);
  // σ_S(x) as computed (≥ σ(x) in exact arithmetic); NaN when K_S does not factor.
  double SubsetSd(const double* scaled);

 private:
  std::shared_ptr<const PerceptionModel> model_;
  std::vector<double> boundaries_;
  int level_ = 0;
  int neighbours_ = 0;
  double full_sd_margin_ = 0.0;     // √m_n
  double mean_margin_ = 0.0;        // rounding of a computed μ
  double subset_var_margin_ = 0.0;  // m_S
  std::vector<std::pair<double, int>> dist_;
  Eigen::MatrixXd ks_;
  Eigen::VectorXd kx_;
};

// Estimated precision of a region (§11): the mean confidence over `samples` points drawn
// with SampleRegion(seed), and its standard error (sd / √samples). Also the variety of the
// same points (§4: mean over features of the unbiased sample variance, scaled space).
// Proposals are capped at kEstimateMaxProposalsPerSample × samples: a cover whose real
// acceptance is far below its estimate (a region of tiny slivers between its probe points)
// then gives fewer points, and `samples` says how many (< the request), instead of costing
// seconds of CPU.
inline constexpr std::size_t kEstimateMaxProposalsPerSample = 100;
struct RegionEstimate {
  double precision = 0.0;
  double precision_se = 0.0;
  double variety = 0.0;
  std::size_t samples = 0;  // points used; 0 when fewer than 2 (then all values are NaN)
};
// `cancelled`, when given, is asked before the points are drawn and before each block of
// 256 posterior evaluations (PredictBatch's own blocks, so the estimate is the same);
// Unavailable ("cancelled") once it answered true.
Result<RegionEstimate> EstimateRegion(const RegionCover& cover, std::size_t samples,
                                      std::uint64_t seed,
                                      const std::function<bool()>& cancelled = nullptr);

// The estimates of EstimateRegion for the report's region (region = pvl at c = 0: the PVL
// region itself) of a sequence of classifiers of one level, such as the trade-off curve's
// m = m_min..m_max (issue 19 §3), at a fraction of the cost of one EstimateRegion each.
//
// Each estimate is the mean confidence and variety of `samples` points iid uniform over
// the classifier's PVL region R, as EstimateRegion's, but σ(x) (an O(n²) solve per point)
// is only computed for points not already known. Call j keeps its points P_j (iid uniform
// over R_j) with their confidence. Call j + 1 draws `samples` points y_i iid uniform over
// R_{j+1} (SampleExact on a PvlCover, its own stream), and:
//   * y_i ∉ R_j: y_i is kept, and evaluated;
//   * y_i ∈ R_j: y_i is replaced by the next unused point of P_j that lies in R_{j+1}
//     (skipping the others), whose confidence is known; y_i itself when none is left.
// Given y_i ∈ R_j, y_i is uniform over R_j ∩ R_{j+1}; so is a point of P_j given that it
// lies in R_{j+1}, and P_j is independent of the new draw (another stream). So the points
// are again iid uniform over R_{j+1}: the estimate has EstimateRegion's distribution (a
// test checks both against naive box rejection), with no nesting assumed. The curve's
// regions are nested (the kept list grows with m, and a kept positive only adds votes
// and witnesses), so the evaluations per call are about samples × |R_{j+1} \ R_j| / |R_{j+1}|,
// and over the curve about samples × (1 + ln(|R_last| / |R_first|)) in all.
// Neighbouring estimates share points, so the curve is smoother than independent draws.
// Deterministic per (seed, sequence of classifiers). Not thread-safe (one curve, one chain).
class PvlRegionEstimator {
 public:
  // `perception` and `boundaries` as in RegionSpec; `cover` is the PvlCover's options.
  PvlRegionEstimator(std::shared_ptr<const PerceptionModel> perception,
                     std::vector<double> boundaries, int level, std::size_t samples,
                     std::uint64_t seed, CoverOptions cover = {});
  // The estimate for `classifier` (a classifier of the level, trained on the data every
  // call's classifier shares); samples = 0 and NaN values when its region is empty or
  // gives fewer than 2 points. Errors: InvalidArgument (samples, level, cover options).
  Result<RegionEstimate> Next(std::shared_ptr<const PvlClassifier> classifier);
  // Points whose σ has been computed over all calls (the cost's measure), and fresh
  // points whose confidence ConfidenceShortcut decided as 1.0 without σ.
  std::size_t evaluated() const { return evaluated_; }
  std::size_t skipped() const { return skipped_; }

 private:
  std::shared_ptr<const PerceptionModel> perception_;
  std::vector<double> boundaries_;
  int level_ = 0;
  std::size_t samples_ = 0;
  std::uint64_t seed_ = 0;
  CoverOptions cover_;
  std::uint64_t calls_ = 0;
  std::size_t evaluated_ = 0;
  std::size_t skipped_ = 0;
  std::shared_ptr<const PvlClassifier> previous_;  // null before the first region with points
  Eigen::MatrixXd points_;                         // P_j, scaled, one per row
  std::vector<double> confidence_;                 // confidence of each row of points_
  // Built at the first fresh point and kept: its margins cost O(n) and its buffers O(n).
  std::optional<ConfidenceShortcut> shortcut_;
};

}  // namespace smiled

#endif  // SMILED_REGION_H_
