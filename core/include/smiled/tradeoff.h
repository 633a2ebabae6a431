// smiled/tradeoff.h — the precision–variety trade-off over m (the report's §6.2, Figures
// 6/7; DESIGN §4 "tradeoff").
//
// For one level c and each m in [m_min, m_max], hold-one-out over ALL training faces:
// fold f trains PVL (level c, this m, the fixed r, n, t) on every face but f, then
//   * predicts face f: a positive prediction is correct iff face f's bin is c;
//     precision(m) = #correct positive predictions / #positive predictions over all folds
//     (the precision of the positive predictions on held-out faces). When no fold predicts
//     positive, precision is NaN and `predicted_positive` is 0 (such an m never qualifies
//     for m = auto). Exact: the counts Algorithm 1 makes on data.WithoutFace(f);
//   * variety of the fold: the mean over features of the variance (scaled space) of the
//     uniform distribution on the fold model's positive region R_f, estimated on the
//     variety grid G: 2^variety_grid_bits points (2^18 = 64^3 in 3-D by default), one
//     uniform point in each cell of a regular grid over the domain, jittered from
//     MakeRng(seed, a fixed stream). The estimate is the variance of the points of G where
//     the fold model's PVL is true (the exact point test), computed from their exact integer
//     moments: coordinates are dyadic rationals (20 bits per axis), so the sums are exact
//     and the order of summation cannot matter. variety(m) = the mean of that over the folds
//     whose region holds >= 2 points of G; `empty_folds` counts the folds whose region holds
//     none (empty, or smaller than one grid cell: 1/2^18 of the domain).
// r is resolved once on the full data (r = auto uses every face), so all folds and all m
// share the same r: the curve shows the effect of m only.
//
// Why a grid, not 100 sampled points per fold (the report's §6.2 and, until issue 19, this
// code): both estimate the same quantity, the variance of the uniform distribution on R_f.
// 100 independent points from the exact sampler have a relative standard error of about
// sqrt(2/99) = 14 % per fold, and drawing them needed a cover per fold and m: 2,000 faces ×
// 100 m = 200,000 covers, which did not finish in 590 s. A stratified grid puts about
// vol(R_f) × 2^18 points in the region (2,600 for a region of 1 % of the domain) and its
// error falls faster than that of independent points; and every fold model differs from
// the full-data model at the same m by a few voters (the held-out face, and the kept
// positive that replaces it or the positives its absence reorders), so a fold's moments are
// the full model's corrected at the grid points within r of those voters: no cover and no
// classifier per fold. What a grid cannot see are regions smaller than a cell; they count
// as empty, and with a variance below a cell's (about 2e-5 in [0, 1]^3) they could never be
// the most varied anyway. Beyond the level's positives every m keeps them all in every fold,
// so those points of the curve are equal and m = auto does not pick an m above the
// positives.
//
// m = auto: the m with the largest variety among those with precision >= precision_floor
// (default 0.9); ties go to the smaller m. Unset when no m qualifies (see `message`).
//
// Cost: hold-one-out predictions for every fold and m come from one radius query per face.
// Variety: a fold that lacks one voter of the full model (a negative fold, or a positive
// one: the full model at m + 1 without f) is the full model plus that voter's removal
// moments, which are kept per face and updated only at the grid points whose counts change
// when the full model keeps one more positive per m; folds whose held-out negative reorders
// the positives are corrected at the grid points within r of their changed voters.
// Memory: the grid (about 16 MiB at 2^18 points in 3-D), and the grid points of every
// face's r-ball twice (by face and by point) while they fit `stored_ball_points`; past it
// the removal moments are not kept and each fold is corrected over its voter's ball.
//
// Cancellation: when `cancelled` is set and answers true, the computation stops before the
// next m and returns Unavailable ("cancelled").
//
// Deterministic for a seed. Thread-safety: a pure function of its inputs.
#ifndef SMILED_TRADEOFF_H_
#define SMILED_TRADEOFF_H_

#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "smiled/pvl.h"
#include "smiled/sampler.h"
#include "smiled/status.h"

namespace smiled {

struct TradeoffOptions {
  // A coarse cover for estimates from a few hundred samples (the server's estimated curve).
  static CoverOptions FoldCover() {
    CoverOptions c;
    c.target_acceptance = 0.3;
    c.min_depth = 2;
    c.max_cells = std::size_t{1} << 13;
    return c;
  }

  int m_min = 1;                 // first m of the curve. Range [1, m_max].
  int m_max = 20;                // last m of the curve. Range [m_min, m_min + 999].
  PvlOptions pvl;                // r, n, t (and r_auto_factor); pvl.m is ignored
  double precision_floor = 0.9;  // m = auto needs precision >= this. Range [0, 1].
  // log2 of the variety grid's points (split evenly over the features, at most 16 bits
  // each, and bits per feature × features <= 24). Range [1, 24].
  int variety_grid_bits = 18;
  std::uint64_t seed = 0;  // variety grid seed
  // Memory bound: the grid points of every face's r-ball are listed once while the lists
  // hold at most this many entries (4 bytes each; 2^24 = 64 MiB); past it (a large r on
  // many faces) they are found again whenever a ball is visited. Same result either way.
  // Range [0, 2^28].
  std::size_t stored_ball_points = std::size_t{1} << 24;
  // Asked before each m (from the computing thread); true = stop with Unavailable.
  // Empty = never cancelled.
  std::function<bool()> cancelled;

  Status Validate() const;
};

struct TradeoffPoint {
  int m = 0;
  double precision = 0.0;      // NaN when predicted_positive == 0
  int predicted_positive = 0;  // folds whose held-out face was predicted positive
  int true_positive = 0;       // ... and is in the level
  double variety = 0.0;        // NaN when no fold's region holds >= 2 grid points
  int variety_folds = 0;       // folds that contributed to variety
  int empty_folds = 0;         // folds whose positive region holds no grid point
};

struct TradeoffResult {
  int level = 0;
  PvlParams params;                  // r, n, t used (m = the auto pick, or 0 when unset)
  int folds = 0;                     // training faces held out in turn
  std::vector<TradeoffPoint> curve;  // one per m, ascending
  std::optional<int> auto_m;         // m = auto
  std::string message;               // why auto_m is unset, else empty
  double seconds = 0.0;              // wall time of the computation
};

// Errors: InvalidArgument for bad options or level; fewer than 2 faces ("data"); the
// AutoRadius errors when r is auto.
Result<TradeoffResult> ComputeTradeoff(const PvlData& data, int level,
                                       const TradeoffOptions& options = {});

// m = auto of `curve` for `precision_floor` (the rule above): sets auto_m, params.m (0 when
// unset) and message. ComputeTradeoff ends with it; a computed curve re-chosen for another
// floor equals the curve computed with that floor, so callers cache one curve for every
// floor.
void ChooseAutoM(double precision_floor, TradeoffResult* curve);

// The variety grid of `data` for options.variety_grid_bits and options.seed: one row per
// point, scaled space, in the order variety uses (for tests and diagnostics). Errors:
// InvalidArgument ("variety_grid_bits") as ComputeTradeoff.
Result<Eigen::MatrixXd> TradeoffVarietyGrid(const PvlData& data, const TradeoffOptions& options);

}  // namespace smiled

#endif  // SMILED_TRADEOFF_H_
