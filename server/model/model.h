// server/model/model.h — one published model version: what the trainer decided (bins,
// ANOVA, post-hoc, PVL reports, the perception model's θ; the JSON document of GET /v1/model)
// and the runtime that generation needs (per-level PVL classifiers with their sampling
// covers, the perception model conditioned on θ, and calibrated region covers, DESIGN §11).
//
// A Model is built either by the trainer (ModelDocument from a training run) or from a
// persisted document (restart, pinned `model_version`); both paths go through
// Model::Create(document), so a restored version samples byte-identically to the original
// (DESIGN §4: same model version + parameters + seed => the same points).
//
// The perception model (DESIGN §11) is rebuilt with PerceptionModel::Condition(θ) from the
// θ the trainer fitted and persisted, so replicas and restarts rebuild it identically
// without refitting. A document without θ (written before issue 13, or whose fit failed)
// has no perception model: generation then behaves as min_confidence = 0 with a note.
//
// Thread-safety: immutable after Create except internal caches (classifiers and region
// covers for non-default parameters, estimates, trade-off curves), guarded by their own
// mutex; every const method may be called from any number of threads.
#ifndef SMILED_SERVER_MODEL_MODEL_H_
#define SMILED_SERVER_MODEL_MODEL_H_

#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "smiled/features.h"
#include "smiled/perception.h"
#include "smiled/pvl.h"
#include "smiled/region.h"
#include "smiled/sampler.h"
#include "smiled/scaling.h"
#include "smiled/status.h"
#include "smiled/tradeoff.h"

namespace smiled::server {

// A face the model was trained on.
struct ModelFace {
  std::string id;
  double features[3] = {0, 0, 0};  // raw units, kFeatureNames order
  double mean = 0.0;               // mean quality rating
  int bin = 0;                     // bin index
  std::int64_t n = 0;              // ratings of the face (0: unknown, an old document)
  // Standard error of the mean (DESIGN §3 se = sd/√n, or the pooled fallback, see
  // se_pooled); NaN when unknown (an old document).
  double se = std::numeric_limits<double>::quiet_NaN();
  // se came from the pooled within-face sd (n < 2 or sd = 0): se = pooled_sd / √max(n, 1).
  bool se_pooled = false;
};

// What rebuilds the perception model of a version, and what its fit reported.
struct PerceptionDocument {
  GpHyperparameters theta;  // θ: ℓ (kFeatureNames order), σ_f, σ_n, μ0
  double log_marginal_likelihood = 0.0;
  double loo_rmse = 0.0;
  double loo_coverage90 = 0.0;
  PerceptionFitSummary fit;  // starts, iterations, best_start, message (seconds unused)
  double pooled_sd = 0.0;    // the within-face sd the se fallback uses
  // The default min_confidence c of the published report (--min-confidence at training).
  double min_confidence = 0.9;
};

// Everything a model version is rebuilt from, plus what it reports. `json` is the
// complete GET /v1/model document; the other fields are parsed from (or written into) it.
struct ModelDocument {
  std::int64_t version = 0;
  std::string created_at;
  std::string fingerprint;
  std::vector<std::string> labels;  // bin labels, index order
  std::vector<ModelFace> faces;     // used faces
  Scaling scaling;
  PvlOptions pvl_defaults;  // m, n, t, r (unset = auto), r_auto_factor
  // θ of the perception model; unset when the document has none (then `perception_note`
  // says why: an old document, or the fit failed at training).
  std::optional<PerceptionDocument> perception;
  std::string perception_note;
  std::string json;
};

// The perception model's data of a document (DESIGN §11): x = the used faces' features in
// the document's scaled space, y = their means, se = their standard errors (NaN when the
// document has none: PerceptionData::Validate then names "se").
PerceptionData PerceptionDataOf(const ModelDocument& document);
// The level boundaries of a document's bins (LevelBoundaries of each bin's smallest and
// largest face mean). Errors: LevelBoundaries' (field "bins").
Result<std::vector<double>> BoundariesOf(const ModelDocument& document);

// Per-request PVL parameters (GET /v1/smiles?m=&r=&n=&t=); unset = the model's default.
struct PvlOverrides {
  std::optional<int> m;
  std::optional<double> r;
  std::optional<int> n;
  std::optional<double> t;
  bool r_auto = false;  // r = auto requested explicitly (overrides a fixed default r)
  bool m_auto = false;  // m = auto: resolved by Model::AutoM before sampling
  bool empty() const { return !m && !r && !n && !t && !r_auto && !m_auto; }
};

// m of a parameter set in cache keys and fingerprints: the number as given, or
// "positives" for the default rule (DefaultM of each level's positives, smiled/pvl.h).
inline std::string MKey(const PvlOptions& o) { return o.m ? std::to_string(*o.m) : "positives"; }

// Default hold-one-out precision floor of m = auto and of GET /v1/model/tradeoff.
inline constexpr double kDefaultPrecisionFloor = 0.9;
// Default min_confidence c (--min-confidence, DESIGN §11).
inline constexpr double kDefaultMinConfidence = 0.9;
// Monte Carlo sample size of an estimated precision (GET /v1/smiles, the model report) and
// of the trade-off curve's per-m estimate (kept small: one cover and estimate per m).
inline constexpr std::size_t kEstimateSamples = 2000;
inline constexpr std::size_t kTradeoffEstimateSamples = 500;
// Seed of every estimate (deterministic: the same model gives the same figures).
inline constexpr std::uint64_t kEstimateSeed = 17002;

// The calibrated region of a generation call (DESIGN §11): region = pvl is
// PVL ∧ confidence ≥ c, region = perception is confidence ≥ c. c = 0 with pvl is the
// report's region, sampled by the PVL cover exactly as before issue 13.
struct Calibration {
  double min_confidence = 0.0;  // c, in [0, 1)
  RegionKind region = RegionKind::kPvl;
  // InvalidArgument naming "min_confidence" when c is outside [0, 1) or not finite.
  Status Validate() const;
};

// The perception model's answer at one point.
struct PointPerception {
  PerceptionPrediction quality;    // posterior mean and sd of the latent mean rating
  std::vector<double> confidence;  // per level, index order
};

struct SmilesResult {
  int level = 0;
  std::string label;
  PvlParams params;
  bool m_auto = false;  // params.m was chosen by m = auto
  std::uint64_t seed = 0;
  std::vector<std::array<double, 3>> points;  // raw units
  double acceptance_rate = 0.0;
  std::size_t proposals = 0;
  // The calibration used (c = 0 when the model has no perception model).
  Calibration calibration;
  // Per point, when the model has a perception model (else empty): confidence(x, level)
  // and the posterior quality.
  std::vector<double> confidence;
  std::vector<PerceptionPrediction> quality;
  // Estimated precision and variety of the region sampled (unset without perception model).
  std::optional<RegionEstimate> estimate;
  std::string note;  // e.g. why min_confidence was ignored; empty when nothing to say
};

// The estimated precision and variety of one setting over the trade-off's m (DESIGN §11).
enum class AutoMBy { kHoldout, kEstimated };
std::string_view AutoMByName(AutoMBy by);                       // "holdout", "estimated"
std::optional<AutoMBy> AutoMByFromName(std::string_view name);  // nullopt if unknown

// The trade-off curve (hold-one-out, smiled/tradeoff.h) with, per m, the estimated
// precision and variety of the full-data classifier's region (region = pvl at c = 0,
// kTradeoffEstimateSamples samples; empty without a perception model).
struct ModelTradeoff {
  TradeoffResult holdout;
  std::vector<RegionEstimate> estimated;  // one per holdout.curve point, or empty
  // m = auto by estimated precision: the largest estimated variety among the m whose
  // estimated precision ≥ the floor (ties: the smaller m); unset when none (see message).
  std::optional<int> auto_m_estimated;
  std::string estimated_message;
  double estimated_seconds = 0.0;  // wall time of `estimated` (holdout.seconds is the rest)
};

// What GET /v1/model reports per level for the default setting (DESIGN §11).
struct PerceptionLevelReport {
  RegionEstimate report;             // region = pvl at c = 0: the report's setting
  RegionEstimate pvl;                // region = pvl at the default c
  RegionEstimate perception;         // region = perception at the default c
  double best_confidence_pvl = 0.0;  // RegionStats::best_confidence of the c covers
  double best_confidence_perception = 0.0;
};

class Model {
 public:
  // Validates the document and builds the runtime (classifier + cover per level at the
  // default parameters). Errors: InvalidArgument/DataLoss when the document is inconsistent;
  // the PVL errors (e.g. r = auto with too few faces).
  // `render`, when given, writes document.json from the built model (the trainer: the
  // per-level PVL reports come from the classifiers built here, so PVL is trained once per
  // model); without it, document.json is kept as given (a persisted document).
  // `cancelled`, when given, is asked between the stages of the build (each level's
  // classifiers, every batch of a region cover's σ expansions, each estimate of `render`);
  // once it answers true, Create returns Unavailable ("cancelled") within a fraction of a
  // second (a shutdown during a training of 2,000 faces, which takes 20-35 s).
  using Renderer = std::function<std::string(const Model&)>;
  static Result<std::shared_ptr<const Model>> Create(
      ModelDocument document, const Renderer& render = nullptr,
      const std::function<bool()>& cancelled = nullptr);

  // --- perception (DESIGN §11)
  // Null when the document has no perception model (document().perception_note says why).
  const PerceptionModel* perception() const { return perception_.get(); }
  // Level boundaries b_0 < … on the rating scale (LevelBoundaries of the bins' face means).
  const std::vector<double>& boundaries() const { return boundaries_; }
  // The perception model at a raw point. Errors: FailedPrecondition without a model.
  Result<PointPerception> Perceive(const double raw[3]) const;
  // The estimated precision and variety of `level`'s region for these parameters
  // (kEstimateSamples, kEstimateSeed; cached per arguments). Errors: as Sample;
  // FailedPrecondition without a perception model.
  Result<RegionEstimate> Estimate(int level, const PvlOverrides& overrides,
                                  const Calibration& calibration) const;
  // The three default settings of one level (see PerceptionLevelReport). Errors: Estimate's.
  Result<PerceptionLevelReport> DefaultReport(int level) const;
  // The largest confidence the region's cover saw (what an empty region's 422 reports).
  // Errors: as Estimate.
  Result<double> BestConfidence(int level, const PvlOverrides& overrides,
                                const Calibration& calibration) const;
  // The default c of this version's report (document().perception, else 0).
  double default_min_confidence() const;
  // The perception model's closed-form leave-one-out diagnostics (the calibration plot),
  // computed at the first call (O(n³/3): about half a second at 2,000 faces) and kept;
  // concurrent first calls wait for one computation. Null without a perception model.
  std::shared_ptr<const LooDiagnostics> LeaveOneOut() const;

  std::int64_t version() const { return doc_.version; }
  const std::string& created_at() const { return doc_.created_at; }
  const std::string& fingerprint() const { return doc_.fingerprint; }
  const std::string& json() const { return doc_.json; }
  const std::vector<std::string>& labels() const { return doc_.labels; }
  const ModelDocument& document() const { return doc_; }
  const PvlData& data() const { return data_; }
  const Scaling& scaling() const { return doc_.scaling; }
  // The default parameters with r resolved (level 0's classifier's params).
  PvlParams default_params() const;
  // What training `level`'s classifier at the default parameters found (margins, kept).
  const PvlLevelReport& level_report(int level) const;

  // A level given as a label ("High", case-insensitive) or a bin index ("3").
  // Errors: InvalidArgument naming field "level" and listing the valid values.
  Result<int> ResolveLevel(std::string_view level) const;

  // `count` points uniform over the level's region: the PVL region at c = 0 (today's
  // points, bit for bit), else the calibrated region of `calibration`. Errors:
  // InvalidArgument for bad overrides (field "m", "r", "n", "t"), a bad c
  // ("min_confidence") or region = perception without a perception model ("region");
  // FailedPrecondition when the region is empty (the message names the parameters, and for
  // a calibrated region the level, c and the best confidence there); Unavailable if
  // sampling hit its attempt cap.
  Result<SmilesResult> Sample(int level, std::size_t count, std::uint64_t seed,
                              const PvlOverrides& overrides,
                              const Calibration& calibration = {}) const;

  // Whether the level's PVL region (c = 0) is empty for these parameters. Errors: as Sample.
  Result<bool> PvlRegionEmpty(int level, const PvlOverrides& overrides) const;

  // The parameters `overrides` resolve to for `level` (r = auto resolved). Errors: as Sample.
  Result<PvlParams> Params(int level, const PvlOverrides& overrides) const;

  // Whether facial-space point `raw` (raw units) is in `level`'s positive region.
  Result<bool> Predict(int level, const double raw[3], const PvlOverrides& overrides) const;

  // The precision–variety curve (DESIGN §4). Results are cached per arguments. Requests
  // for a curve being computed wait for that one computation (single flight); at most
  // MaxConcurrentTradeoffs() distinct curves are computed at once in the process (over
  // every Model): beyond that, Unavailable (a 503 + Retry-After), so tradeoff requests
  // cannot hold every worker. A computation stops (Unavailable) once CancelTradeoffs() was
  // called or the Model is being destroyed.
  //
  // SetMaxConcurrentTradeoffs is a process-wide setting (--tradeoff-concurrency), made by
  // app.cpp before the server starts; n is clamped to [1, 64]. Thread-safe.
  static void SetMaxConcurrentTradeoffs(int n);
  static int MaxConcurrentTradeoffs();
  // How long a request waits for a slot before Unavailable (15 s by default; clamped to
  // [1 ms, 10 min]). Process-wide; tests lengthen it so that what they check does not
  // depend on how fast this machine computes a curve. Thread-safe.
  static void SetTradeoffWait(std::chrono::milliseconds wait);
  // Shutdown (cancel = true): running curves stop at their next fold (Unavailable) and new
  // ones are refused; false lets curves run again (tests). Process-wide. Thread-safe.
  static void CancelTradeoffs(bool cancel = true);
  static bool TradeoffsCancelled();
  // Curves in this model's cache (what the warm-up has finished, among others).
  std::size_t CachedTradeoffs() const;
  // When on (app.cpp turns it on for `serve`; off by default, e.g. in tests), Create starts
  // a background thread that computes every level's default curve (what GET
  // /v1/model/tradeoff?level= and m = auto ask for), so those are cache hits. The thread
  // stops early on CancelTradeoffs() or when the Model is destroyed (which joins it).
  static void SetWarmUpTradeoffs(bool on);
  static constexpr int kAutoMMax = 100;  // m = auto searches 1..min(positives, this)
  Result<std::shared_ptr<const ModelTradeoff>> Tradeoff(int level, int m_min, int m_max,
                                                        const PvlOverrides& overrides,
                                                        double precision_floor) const;
  // m = auto (DESIGN §4): the largest-variety m in 1..min(positives, 100) whose hold-one-out
  // (by = kHoldout) or estimated (kEstimated, DESIGN §11) precision is at least
  // `precision_floor`, from the (cached) trade-off curve. Errors: as Tradeoff;
  // FailedPrecondition when no m reaches the floor, or kEstimated without perception model.
  Result<int> AutoM(int level, const PvlOverrides& overrides, double precision_floor,
                    AutoMBy by = AutoMBy::kHoldout) const;

  ~Model();
  Model(const Model&) = delete;
  Model& operator=(const Model&) = delete;

 private:
  struct LevelRuntime {
    PvlClassifier classifier;
    PvlCover cover;
  };
  Model(ModelDocument doc, PvlData data) : doc_(std::move(doc)), data_(std::move(data)) {}
  Status BuildPerception();  // perception_, boundaries_ from doc_ (model_perception.cpp)
  Result<PvlOptions> Resolve(const PvlOverrides& overrides) const;
  Result<std::shared_ptr<const LevelRuntime>> Runtime(int level, const PvlOverrides& o) const;
  // The calibrated region cover of (level, PVL parameters, c, region), cached.
  Result<std::shared_ptr<const RegionCover>> Region(int level, const PvlOverrides& o,
                                                    const Calibration& calibration) const;
  Result<std::shared_ptr<const RegionCover>> BuildRegion(const PvlClassifier& classifier, int level,
                                                         const Calibration& calibration,
                                                         const CoverOptions& options) const;
  // Per point confidence and quality, and the estimate of the region sampled.
  Status FillPerception(const PvlOverrides& overrides, SmilesResult* out) const;
  Result<SmilesResult> SampleCalibrated(int level, std::size_t count, std::uint64_t seed,
                                        const PvlOverrides& overrides, SmilesResult out) const;
  std::vector<RegionEstimate> EstimateCurve(int level, const PvlOverrides& overrides,
                                            const TradeoffResult& curve) const;
  static void ChooseEstimatedM(double precision_floor, ModelTradeoff* curve);
  // The trade-off section (model.cpp): one curve computed (no cache), the background
  // warm-up of the default curves, and the number of faces in `level`.
  Result<std::shared_ptr<const ModelTradeoff>> ComputeCurve(int level,
                                                            const PvlOverrides& overrides,
                                                            TradeoffOptions t) const;
  // Adds `curve` under `key` (cache_mu_ held), emptying a full cache first.
  void CacheTradeoff(const std::string& key, std::shared_ptr<const ModelTradeoff> curve) const;
  void StartWarmUp();
  int LevelPositives(int level) const;
  struct TradeoffFlight {
    std::mutex mu;
    std::condition_variable cv;
    std::optional<Result<std::shared_ptr<const ModelTradeoff>>> result;  // GUARDED_BY(mu)
  };

  ModelDocument doc_;
  PvlData data_;
  std::vector<std::shared_ptr<const LevelRuntime>> defaults_;  // one per level
  std::shared_ptr<const PerceptionModel> perception_;          // null: none
  // σ bounds at points for the region sampler; null below kSdGridMinFaces faces (where the
  // exact σ is cheap) or without a perception model.
  std::shared_ptr<const PosteriorSdGrid> sd_grid_;
  std::vector<double> boundaries_;
  // Region covers of the default settings (every level; pvl and perception at the
  // document's c, pvl at c = 0), built by Create and immutable after it.
  std::map<std::string, std::shared_ptr<const RegionCover>> region_defaults_;
  // Create's `cancelled`, while Create runs (the model is not shared yet); empty after.
  std::function<bool()> building_cancelled_;

  // Classifiers for non-default parameters, least recently used last.
  static constexpr std::size_t kCacheCapacity = 64;
  mutable std::mutex cache_mu_;
  mutable std::list<std::pair<std::string, std::shared_ptr<const LevelRuntime>>>
      runtime_cache_;  // GUARDED_BY(cache_mu_)
  mutable std::list<std::pair<std::string, std::shared_ptr<const RegionCover>>>
      region_cache_;                                              // GUARDED_BY(cache_mu_)
  mutable std::map<std::string, RegionEstimate> estimate_cache_;  // GUARDED_BY(cache_mu_)
  mutable std::map<std::string, std::shared_ptr<const ModelTradeoff>>
      tradeoff_cache_;  // GUARDED_BY(cache_mu_)
  mutable std::map<std::string, std::shared_ptr<TradeoffFlight>>
      tradeoff_flights_;  // GUARDED_BY(cache_mu_): curves being computed
  mutable std::mutex loo_mu_;
  mutable std::shared_ptr<const LooDiagnostics> loo_;  // GUARDED_BY(loo_mu_)
  std::atomic<bool> stopping_{false};                  // set by ~Model
  std::thread warm_up_;                                // StartWarmUp's thread (joined by ~Model)
};

}  // namespace smiled::server

#endif  // SMILED_SERVER_MODEL_MODEL_H_
