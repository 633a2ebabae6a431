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
// c = 0 with region = pvl is the report's region, but callers that need today's exact
// points for c = 0 use PvlCover/SampleExact directly (this cover's proposals differ).
//
// Thread-safety: RegionCover is immutable; sampling is reentrant (each call owns its Rng).
#ifndef SMILED_REGION_H_
#define SMILED_REGION_H_

#include <memory>
#include <optional>
#include <string_view>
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

struct RegionSpec {
  RegionKind kind = RegionKind::kPvl;
  // The level's PVL classifier (required for kPvl, ignored for kPerception). Its data's
  // domain is the sampling domain for both kinds.
  std::shared_ptr<const PvlClassifier> classifier;
  std::shared_ptr<const PerceptionModel> perception;  // required
  std::vector<double> boundaries;                     // LevelBoundaries()
  int level = 0;                                      // in [0, boundaries.size()]
  double min_confidence = 0.9;                        // c, in [0, 1)
  // For kPerception (no classifier): the domain in scaled space. Empty = the PVL data's.
  Eigen::VectorXd domain_lower;
  Eigen::VectorXd domain_upper;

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
  // Errors: RegionSpec::Validate, CoverOptions::Validate.
  static Result<RegionCover> Build(RegionSpec spec, const CoverOptions& options = {});

  const RegionSpec& spec() const;
  const RegionStats& stats() const;
  int dim() const;
  // The exact membership test at a scaled point; `confidence`, when not null, receives
  // confidence(x, level) (computed whenever PVL(x) holds or kind is kPerception).
  bool Contains(const double* scaled, double* confidence = nullptr) const;
  // One proposal from the in ∪ boundary cells into `out` (dim() doubles, scaled); true
  // iff accepted. Precondition: !stats().cover.empty.
  bool ProposeOne(Rng& rng, double* out) const;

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

// Estimated precision of a region (§11): the mean confidence over `samples` points drawn
// with SampleRegion(seed), and its standard error (sd / √samples). Also the variety of the
// same points (§4: mean over features of the unbiased sample variance, scaled space).
struct RegionEstimate {
  double precision = 0.0;
  double precision_se = 0.0;
  double variety = 0.0;
  std::size_t samples = 0;  // 0 when the region is empty (then all values are NaN)
};
Result<RegionEstimate> EstimateRegion(const RegionCover& cover, std::size_t samples,
                                      std::uint64_t seed);

}  // namespace smiled

#endif  // SMILED_REGION_H_
