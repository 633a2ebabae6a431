// smiled/sampler.h — exact, fast sampling of a PVL level's positive region (DESIGN §4).
//
// Target distribution: uniform over {x in the domain : PVL(x) true}, the distribution of
// naive box rejection sampling (propose x uniform in the domain, keep it iff PVL(x)).
//
// Method (DESIGN §4, "beyond the report"): per classifier, a PvlCover is built once — a
// 2^d-tree (octree for d = 3) over the domain whose cells are classified conservatively
// against the r-spheres of all voters (kept positives ∪ negatives):
//   * a sphere is wholly-containing, wholly-missing or crossing a cell (with a safety margin
//     for rounding, so "wholly" is never wrong for the distance test PVL uses);
//   * with W_in/V_in the witnesses/votes of the wholly-containing spheres and kc/nc the
//     crossing positives/negatives, PVL is the same at every point of the cell when
//       W_in >= n and V_in/(W_in + nc) >= t                         → cell "in",  or
//       W_in + kc + nc < n or (V_in+kc)/(W_in+kc+max(0,n-W_in-kc)) < t → cell "out"
//     (in particular when no sphere crosses the cell: the neighbour set is constant);
//   * the rest are "boundary" cells, subdivided breadth-first until the in-volume is at
//     least `min_acceptance` of the in ∪ boundary volume, or the acceptance estimated by
//     probing boundary cells at their child centres reaches `target_acceptance` (or a
//     depth/cell limit is hit). Boundary cells whose probes are all positive stop early.
// Sampling picks an in-or-boundary cell with probability exactly proportional to its volume
// (integer volumes, guide table + linear scan, O(1) expected), a uniform point in it, and
// accepts it directly in an in-cell or after the exact PVL point test (only the cell's
// crossing spheres need testing) in a boundary cell. This is rejection sampling from a
// superset of the region, so accepted points are exactly uniform over the region whatever
// the cover looks like; the cover only decides the speed. The acceptance is at least
// stats().acceptance_lower_bound and about stats().acceptance_estimate (>= 0.6 by default;
// the tests check the measured acceptance is >= 0.5), and the cost of a sample does not
// depend on how small the region is.
//
// Determinism: the cover build is deterministic; SampleExact / SampleNaive draw from
// MakeRng(seed, stream) only, so the same classifier data + parameters + seed give
// byte-identical points on every platform, also after rebuilding from plain data.
//
// Thread-safety: PvlCover is immutable; sampling functions are reentrant (each call owns
// its Rng), so one cover may serve many threads at once.
#ifndef SMILED_SAMPLER_H_
#define SMILED_SAMPLER_H_

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "smiled/pvl.h"
#include "smiled/random.h"
#include "smiled/status.h"

namespace smiled {

struct CoverOptions {
  // Stop refining once in-volume / (in + boundary volume) >= this: a guaranteed acceptance.
  // Range (0, 0.99].
  double min_acceptance = 0.5;
  // ... or once the estimated acceptance (boundary cells probed at their 2^d child centres
  // with the exact test, midpoint rule) >= this; cheaper covers whose measured acceptance
  // stays above 0.5. Set it to 0.99 to rely on the guaranteed bound alone. Range (0, 0.99].
  double target_acceptance = 0.6;
  // Boundary cells are subdivided at least to this depth (smaller point-test lists).
  // Range [0, max_depth].
  int min_depth = 3;
  // Deepest subdivision; also capped at floor(124 / dim) so volumes stay exact integers in
  // 128 bits (40 levels in 3-D: cells down to 1e-12 of the domain). Range [0, 50].
  int max_depth = 40;
  // Upper bound on the leaf cells (in + boundary) kept. Range [1, 1 << 26].
  std::size_t max_cells = std::size_t{1} << 18;
  // Keep the "out" cells too (diagnostics and tests only; not used by sampling).
  bool keep_out_cells = false;

  Status Validate() const;
};

// What a build produced.
struct CoverStats {
  std::size_t in_cells = 0;
  std::size_t boundary_cells = 0;
  std::size_t crossing_entries = 0;       // total length of the boundary cells' sphere lists
  double in_volume_fraction = 0.0;        // of the domain
  double boundary_volume_fraction = 0.0;  // of the domain
  // in / (in + boundary) volume: the acceptance of SampleExact is at least this.
  double acceptance_lower_bound = 0.0;
  // Deterministic estimate of SampleExact's acceptance (>= the bound).
  double acceptance_estimate = 0.0;
  int depth = 0;            // deepest level reached
  bool empty = false;       // no in or boundary cell: PVL is false everywhere in the domain
  bool target_met = false;  // acceptance_lower_bound >= options.min_acceptance
  double build_seconds = 0.0;
};

enum class CellState { kIn, kBoundary, kOut };

// One cell of the cover, for inspection.
struct CoverCell {
  Eigen::VectorXd lower;  // scaled space
  Eigen::VectorXd upper;
  CellState state = CellState::kIn;
  int depth = 0;
};

// The conservative cell test PvlCover is built with (see above), for covers that intersect
// PVL with other conditions (smiled/region.h). A box is classified against the r-spheres of
// the voters in its parent's crossing list, with the same safety margin, so "in" / "out"
// is never wrong for the point test Predict (= PvlClassifier::Predict) uses.
// Immutable after construction (it copies the voters); const methods are reentrant.
class PvlCellTest {
 public:
  explicit PvlCellTest(const PvlClassifier& classifier);

  int num_voters() const { return static_cast<int>(positive_.size()); }
  // Classifies the box [lo, hi] (dim doubles each) that lies in a parent box with the
  // wholly-containing witnesses / votes *w_in / *v_in and crossing voters [begin, end)
  // (the root: 0, 0 and every voter). Adds the spheres that wholly contain the box to
  // *w_in / *v_in. kBoundary: appends the box's crossing voters to *crossing. kIn / kOut:
  // PVL is the same at every point of the box, and *crossing is left unchanged.
  CellState Classify(const double* lo, const double* hi, const std::uint32_t* begin,
                     const std::uint32_t* end, int* w_in, int* v_in,
                     std::vector<std::uint32_t>* crossing) const;
  // PVL at a point x of a box with the counts and crossing list Classify gave it.
  bool Predict(int w_in, int v_in, const std::uint32_t* begin, const std::uint32_t* end,
               const double* x) const;

 private:
  int dim_ = 0;
  int n_ = 0;
  double t_ = 0.0;
  double r_ = 0.0;
  double r_in_ = 0.0;           // r minus the safety margin
  double r_out_ = 0.0;          // r plus the safety margin
  std::vector<double> voters_;  // row-major
  std::vector<char> positive_;
  // Voters at exactly the same point enter and leave every neighbourhood together: group_[j]
  // is the first voter at voter j's point, and grouped_ says whether any two coincide. The
  // out test then bounds the vote fraction over whole groups (CoincidentOut in sampler.cpp),
  // so a region whose every neighbourhood has a fraction below t — e.g. four faces of four
  // levels at each point, 0.25 < t = 0.3 — is proved empty rather than left to the sampler.
  std::vector<std::uint32_t> group_;
  bool grouped_ = false;
};

class PvlCover {
 public:
  // Builds the cover of `classifier`'s positive region over its data's domain.
  // Errors: InvalidArgument for bad options.
  static Result<PvlCover> Build(const PvlClassifier& classifier, const CoverOptions& options = {});

  const PvlClassifier& classifier() const;
  const CoverStats& stats() const;

  // Cells in sampling order: in and boundary cells, then (if kept) out cells.
  std::size_t num_cells() const;
  CoverCell cell(std::size_t i) const;
  // PVL at a point inside boundary-or-in cell i (its local test; equals the classifier's).
  bool CellPredict(std::size_t i, const double* scaled) const;

  // Proposes one point (scaled, dim() doubles written to `out`) from the in ∪ boundary cells;
  // returns true iff it is accepted. Precondition: !stats().empty.
  bool ProposeOne(Rng& rng, double* out) const;

  struct Impl;

 private:
  explicit PvlCover(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}
  std::shared_ptr<const Impl> impl_;
};

enum class SampleTermination {
  kCompleted,          // `count` points drawn
  kEmptyRegion,        // PVL is false everywhere in the domain (see message for parameters)
  kAttemptCapReached,  // max_attempts proposals without reaching count; points are partial
};
std::string_view SampleTerminationName(SampleTermination t);  // "completed", ...

struct SampleOptions {
  std::size_t count = 1;   // points wanted. Range [0, 1e8].
  std::uint64_t seed = 0;  // MakeRng(seed, stream)
  std::uint64_t stream = 0;
  // Safety cap on proposals; 0 = auto: 1e6 + 1000 × count (exact), 1e6 + 1e4 × count (naive).
  std::size_t max_attempts = 0;

  Status Validate() const;
};

struct SampleResult {
  Eigen::MatrixXd points;  // rows = accepted samples, raw units (Scaling::Inverse)
  Eigen::MatrixXd scaled;  // the same rows in scaled space
  std::size_t proposals = 0;
  std::size_t accepted = 0;
  double acceptance_rate = 0.0;  // accepted / proposals (0 when no proposal was made)
  SampleTermination termination = SampleTermination::kCompleted;
  std::string message;  // why, with level and m, r, n, t, when not completed
};

// Exact fast sampler (see above). Errors: InvalidArgument for bad options.
Result<SampleResult> SampleExact(const PvlCover& cover, const SampleOptions& options);

// Naive box rejection: uniform proposals in the domain, accepted iff classifier.Predict.
// The reference distribution; it cannot tell an empty region from a small one and stops
// at the attempt cap. Errors: InvalidArgument for bad options.
Result<SampleResult> SampleNaive(const PvlClassifier& classifier, const SampleOptions& options);

}  // namespace smiled

#endif  // SMILED_SAMPLER_H_
