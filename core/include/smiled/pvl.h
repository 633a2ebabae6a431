// smiled/pvl.h — Precision–Variety Learning (PVL), Algorithm 1 of the report
// (Sohre, Adeagbo, Guy, TR 17-002) as DESIGN §4 states it, one-vs-rest per level.
//
//   1. pos = training faces whose bin is the level c, neg = all other training faces.
//   2. rank pos by distance (scaled space) to their nearest negative, descending, ties by
//      face id (byte-wise string compare, ascending); keep the first m (m >= #pos keeps all;
//      the default m grows with #pos, DefaultM below).
//   3. x is positive iff, among kept-pos ∪ neg at distance < r (strict) of x, there are
//      witnesses >= n and (double)votes / (double)witnesses >= t (3 of 10 passes t = 0.3).
//
// r = auto (the default): r_auto_factor (1.05) × the median, over the used faces, of the
// distance to the n-th nearest *other* face (scaled space). 0.4950 on the default 4×4×4
// sweep under minmax with n = 6.
//
// Types:
//   PvlDataset    plain data a model is (re)built from: ids, raw features, bin labels,
//                 scaling; what the server persists. Rebuilding from the same numbers gives
//                 a classifier that answers, and a cover (sampler.h) that samples, identically.
//   PvlData       the validated, scaled, immutable form of a PvlDataset; shared by every
//                 classifier built from it (cheap to copy).
//   PvlClassifier one level, one parameter set: the trained Algorithm 1 with a nanoflann
//                 k-d tree over the voters (kept positives ∪ negatives) it owns.
//
// Distances are Euclidean in scaled space, computed by PvlDistance below (fixed summation
// order, then sqrt); the k-d tree only proposes candidates and every candidate is re-tested
// with PvlDistance(x, p) < r, so the strict inequality holds exactly and a brute-force loop
// over the voters gives the same answer bit for bit.
//
// Thread-safety: PvlData and PvlClassifier are immutable after construction; all const
// methods may be called concurrently from any number of threads.
#ifndef SMILED_PVL_H_
#define SMILED_PVL_H_

#include <cmath>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "smiled/scaling.h"
#include "smiled/status.h"

namespace smiled {

// The canonical distance of PVL: sqrt(sum_i (a_i - b_i)^2), summed in index order.
inline double PvlDistance(const double* a, const double* b, int dim) {
  double s = 0.0;
  for (int i = 0; i < dim; ++i) {
    const double d = a[i] - b[i];
    s += d * d;
  }
  return std::sqrt(s);
}

// Step 3 of Algorithm 1: witnesses >= n and votes/witnesses >= t as a double division.
inline bool PvlDecide(int votes, int witnesses, int n, double t) {
  return witnesses >= n && witnesses > 0 &&
         static_cast<double>(votes) / static_cast<double>(witnesses) >= t;
}

// The default m (issue 19 §2): the report's m = 8 was chosen for its 64-face survey, about
// 16 positives per level. The ranking keeps the m positives farthest from any negative, and
// a query's witnesses are those kept positives and *all* negatives within r, while r = auto
// shrinks as the survey grows (it follows the distance to the n-th nearest face). So a fixed
// m keeps a vanishing share of each level's positives: measured on simulated surveys of
// 2,000 faces (uniform stimuli, tests/bench/default_m_bench.cpp), m = 8 left 8 of 12 levels
// (3 surveys) with no point where the kept positives reach the vote fraction t: an empty
// region.
// The default therefore keeps a fixed share of the level's positives, with the report's
// value as the floor:
//
//     DefaultM(P) = max(kDefaultMFloor, ceil(P / kDefaultMDivisor)) = max(8, ceil(P / 4))
//
// P <= 32 (the report's survey, the 64-face demo) gives m = 8 exactly as before. No cap
// beyond P itself: the classifier's cost does not depend on m (a query counts its witnesses
// within r, never the kept list), and a cap would bring the empty regions back above it.
// Measured (`default_m_bench 3`: 3 seeds per size, 8 ratings per face, r = auto, n = 6,
// t = 0.3, 1,000 points per level; precision = share of points whose true mean rating lies
// in the level's interval; variety = DESIGN §4's, scaled space; means over the levels that
// sample; k as the trainer chooses it, so 32..125 faces have fewer than 12 levels):
//
//   faces   empty levels        precision            variety
//           m=8  1/8  1/4       m=8   1/8   1/4      m=8     1/8     1/4
//     125   2/11 2/11 0/11      0.630 0.630 0.704    0.0246  0.0246  0.0229
//     250   0/12 0/12 0/12      0.679 0.741 0.779    0.0121  0.0236  0.0328
//     500   1/12 0/12 0/12      0.881 0.868 0.868    0.0132  0.0232  0.0256
//   1,000   6/12 0/12 0/12      0.600 0.907 0.922    0.0059  0.0237  0.0373
//   2,000   8/12 0/12 0/12      1.000 0.958 0.950    0.0008  0.0341  0.0424
//   5,000  11/12 0/12 0/12      1.000 0.982 0.977    0.0003  0.0353  0.0427
//
// (m = 8's precision of 1.000 at 2,000 and more is that of the 4 and 1 levels that were not
// empty, each a sliver.) A share of 1/8 still left levels empty at 125 faces and gave less
// variety from 250 faces on; 1/2 and keeping every positive lost precision from 500 faces
// on (at 2,000: 0.911 and 0.740), the report's point that positives near the negatives are
// the imprecise ones. At 32 and 64 faces 1/8 and 1/4 give m = 8 in every level. An explicit m
// (PvlOptions::m set: a request's m, --pvl-m N) is used as given.
inline constexpr int kDefaultMFloor = 8;
inline constexpr int kDefaultMDivisor = 4;
// max(kDefaultMFloor, ceil(positives / kDefaultMDivisor)); positives < 0 counts as 0.
int DefaultM(int positives);

// Parameters of one classifier (DESIGN §2 defaults: m by DefaultM, r = auto, n = 6,
// t = 0.3).
struct PvlOptions {
  // Positives kept per level, in margin order; m >= #positives keeps all. Range [1, 1e6].
  // Unset = DefaultM(the level's positives), resolved per level when a classifier trains.
  std::optional<int> m;
  // Neighbour radius in scaled space (strict <). Unset = auto (§4). Range [1e-12, 1e6].
  std::optional<double> r;
  // Minimum number of witnesses (voters within r). Range [1, 1e6].
  int n = 6;
  // Minimum vote fraction votes/witnesses. Range [0, 1].
  double t = 0.3;
  // r = auto multiplies the median n-th-nearest-other distance by this. Range (0, 100].
  double r_auto_factor = 1.05;

  // InvalidArgument naming the field ("m", "r", "n", "t", "r_auto_factor") when out of range.
  Status Validate() const;
};

// The parameter values a classifier actually used (r resolved when auto).
struct PvlParams {
  int m = 8;
  bool m_default = false;  // m came from DefaultM (PvlOptions::m unset)
  double r = 0.0;
  int n = 6;
  double t = 0.3;
  bool r_auto = true;  // r came from the auto rule
};

// Plain data a PVL model is built from (the used faces of one model version).
struct PvlDataset {
  std::vector<std::string> ids;  // unique face ids, one per row of `features`
  Eigen::MatrixXd features;      // rows = faces, cols = features, raw units
  std::vector<int> labels;       // bin index of each face, in [0, num_levels)
  int num_levels = 0;            // number of bins k (>= 1)
  Scaling scaling;               // fitted on the stimulus set (Scaling::Fit / FromParameters)
  // Sampling domain in raw units; empty = the scaling's stimulus box [lower, upper].
  Eigen::VectorXd domain_lower;
  Eigen::VectorXd domain_upper;

  // InvalidArgument naming the field: sizes, finite values, unique non-empty ids, labels in
  // range, scaling valid and of matching dimension, domain_lower <= domain_upper.
  Status Validate() const;
};

class PvlData {
 public:
  // Validates and scales `dataset`. Errors: PvlDataset::Validate, and at least one face.
  static Result<PvlData> Create(PvlDataset dataset);

  int size() const;        // number of faces
  int dim() const;         // number of features
  int num_levels() const;  // k
  const PvlDataset& dataset() const;
  const Scaling& scaling() const;
  const std::string& id(int face) const;
  int label(int face) const;
  // Row-major scaled coordinates of `face` (dim() doubles).
  const double* scaled_point(int face) const;
  // The sampling domain in scaled space (per feature lower <= upper).
  const Eigen::VectorXd& domain_lower() const;
  const Eigen::VectorXd& domain_upper() const;

  // r = auto (§4): factor × median over faces of the distance to the n-th nearest other
  // face (median of an even count = mean of the two middle values). Errors: InvalidArgument
  // ("n") when there are not more than n faces; OutOfRange ("r") when the result is 0
  // (e.g. every face duplicated n times) — give r explicitly then.
  Result<double> AutoRadius(int n, double factor = 1.05) const;

  // The same data without `face` (hold-one-out); scaling and domain unchanged.
  // Precondition: 0 <= face < size() and size() >= 2.
  PvlData WithoutFace(int face) const;

  struct Impl;

 private:
  explicit PvlData(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}
  std::shared_ptr<const Impl> impl_;
};

// What training decided for one level (the server's GET /v1/model "pvl.levels").
struct PvlLevelReport {
  int level = 0;
  PvlParams params;
  std::vector<std::string> positives;  // ids of the level's faces, dataset order
  std::vector<std::string> ranked;     // all positives in margin order (desc, then id)
  std::vector<double> margins;         // margin of ranked[i]: distance to nearest negative
                                       // (+inf when there are no negatives)
  std::vector<std::string> kept;       // the first min(m, #positives) of `ranked`
  int negatives = 0;                   // number of negative faces
};

// Diagnostic form of one prediction.
struct PvlPrediction {
  bool positive = false;
  int witnesses = 0;  // voters at distance < r
  int votes = 0;      // of which kept positives
};

class PvlClassifier;

namespace internal {
// For the trade-off curve (tradeoff.cpp): the classifier whose voters are `kept` (faces of
// `data`, in this order, as positives) then `negatives` (as negatives), with `params` as
// given (r resolved). Train(data', level, o) equals ClassifierFromVoters(data, level, p, kept,
// negatives) point for point and cover for cover when data' is `data` without some faces,
// and kept / negatives are the faces Train(data', ...) keeps / counts as negatives, in its
// order. Its report() has only level, params, kept and negatives filled.
PvlClassifier ClassifierFromVoters(const PvlData& data, int level, const PvlParams& params,
                                   const std::vector<int>& kept, const std::vector<int>& negatives);
}  // namespace internal

class PvlClassifier {
 public:
  // Trains Algorithm 1 for `level` on `data` with `options` (r resolved here when auto).
  // Errors: InvalidArgument for bad options or a level outside [0, num_levels); the
  // AutoRadius errors. A level without faces trains fine (its region is empty unless t = 0).
  static Result<PvlClassifier> Train(const PvlData& data, int level, const PvlOptions& options);

  // PVL(x) for a point in scaled space (dim() doubles / a vector of size dim()).
  bool Predict(const double* scaled) const { return PredictDetailed(scaled).positive; }
  bool Predict(const Eigen::VectorXd& scaled) const { return Predict(scaled.data()); }
  PvlPrediction PredictDetailed(const double* scaled) const;
  // PVL(x) for a point in raw units (scaled with the data's Scaling first).
  bool PredictRaw(const Eigen::VectorXd& raw) const;

  int level() const;
  int dim() const;
  const PvlParams& params() const;
  const PvlLevelReport& report() const;
  const PvlData& data() const;

  // The voters the k-d tree indexes: kept positives (margin order) then negatives.
  int num_voters() const;
  const double* voter_point(int voter) const;  // scaled, dim() doubles
  bool voter_is_positive(int voter) const;
  int voter_face(int voter) const;  // row in data()

  struct Impl;

 private:
  friend PvlClassifier internal::ClassifierFromVoters(const PvlData&, int, const PvlParams&,
                                                      const std::vector<int>&,
                                                      const std::vector<int>&);
  explicit PvlClassifier(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}
  std::shared_ptr<const Impl> impl_;
};

}  // namespace smiled

#endif  // SMILED_PVL_H_
