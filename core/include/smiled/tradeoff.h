// smiled/tradeoff.h — the precision–variety trade-off over m (the report's §6.2, Figures
// 6/7; DESIGN §4 "tradeoff").
//
// For one level c and each m in [m_min, m_max], hold-one-out over ALL training faces:
// fold f trains PVL (level c, this m, the fixed r, n, t) on every face but f, then
//   * predicts face f: a positive prediction is correct iff face f's bin is c;
//     precision(m) = #correct positive predictions / #positive predictions over all folds
//     (the precision of the positive predictions on held-out faces). When no fold predicts
//     positive, precision is NaN and `predicted_positive` is 0 (such an m never qualifies
//     for m = auto);
//   * draws `samples_per_fold` points (default 100) from the fold model's positive region
//     with the exact sampler (seed, stream = (m << 32) | f) and takes the mean over
//     features of the unbiased sample variance (scaled space). variety(m) = the mean of
//     that over the folds whose region is non-empty and gave >= 2 points (NaN if none).
// r is resolved once on the full data (r = auto uses every face), so all folds and all m
// share the same r: the curve shows the effect of m only.
//
// m = auto: the m with the largest variety among those with precision >= precision_floor
// (default 0.9); ties go to the smaller m. Unset when no m qualifies (see `message`).
//
// Cost: hold-one-out predictions for every fold and m come from one radius query per face
// (no classifier per fold); variety needs a cover per fold and m, reused where the voters
// are the same (see tradeoff.cpp). The result is that of training and building every fold
// from scratch, bit for bit.
//
// Cancellation: when `cancelled` is set and answers true, the computation stops at the next
// fold and returns Unavailable ("cancelled").
//
// Deterministic for a seed. Thread-safety: a pure function of its inputs.
#ifndef SMILED_TRADEOFF_H_
#define SMILED_TRADEOFF_H_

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
  static CoverOptions FoldCover() {
    CoverOptions c;
    c.target_acceptance = 0.3;
    c.min_depth = 2;
    c.max_cells = std::size_t{1} << 13;
    return c;
  }

  int m_min = 1;                     // first m of the curve. Range [1, m_max].
  int m_max = 20;                    // last m of the curve. Range [m_min, m_min + 999].
  PvlOptions pvl;                    // r, n, t (and r_auto_factor); pvl.m is ignored
  double precision_floor = 0.9;      // m = auto needs precision >= this. Range [0, 1].
  int samples_per_fold = 100;        // variety sample size per fold. Range [2, 100000].
  std::uint64_t seed = 0;            // sampling seed
  CoverOptions cover = FoldCover();  // cover of each fold model (coarse: 100 samples)
  // Asked between folds (from the computing thread); true = stop with Unavailable.
  // Empty = never cancelled.
  std::function<bool()> cancelled;

  Status Validate() const;
};

struct TradeoffPoint {
  int m = 0;
  double precision = 0.0;      // NaN when predicted_positive == 0
  int predicted_positive = 0;  // folds whose held-out face was predicted positive
  int true_positive = 0;       // ... and is in the level
  double variety = 0.0;        // NaN when no fold produced >= 2 samples
  int variety_folds = 0;       // folds that contributed to variety
  int empty_folds = 0;         // folds whose positive region was empty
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

}  // namespace smiled

#endif  // SMILED_TRADEOFF_H_
