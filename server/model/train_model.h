// server/model/train_model.h — one training run as a pure function (DESIGN §1): a snapshot
// of the stored survey in, a model version (or why there is none) out. Suppression (pending,
// se outliers) → scaling fitted to every stimulus → rebinning (optimal partition + ANOVA +
// post-hoc) → PVL per bin → the perception model (a GP fitted to the used faces' means and
// se, DESIGN §11) and the estimated precision of the default settings → the model document.
//
// Each used face's se is sd/√n of its ratings (DESIGN §3). A face with n < 2 or sd = 0 has
// no usable sd of its own; it gets the pooled within-face sd of the used faces,
// sqrt(Σ m2_i / Σ (n_i − 1)) over those with n ≥ 2, divided by √max(n, 1) ("se_rule":
// "pooled" in the document; the pooled sd is 0 when no face has two ratings). A fit that
// fails publishes the model without a perception model (the document says why). No store, no clock,
// no randomness: the caller passes the version number, creation time and fingerprint, and persists
// and publishes the result (server/trainer/).
//
// Thread-safety: a free function on values; safe from any thread.
#ifndef SMILED_SERVER_MODEL_TRAIN_MODEL_H_
#define SMILED_SERVER_MODEL_TRAIN_MODEL_H_

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "server/model/model.h"
#include "server/storage/types.h"
#include "smiled/binning.h"
#include "smiled/perception.h"
#include "smiled/pvl.h"
#include "smiled/scaling.h"
#include "smiled/stats.h"

namespace smiled::server {

// What a training run led to. TrainModel answers kPublished (a model to publish),
// kInsignificant, kNoData, kDataProblem or kFailed; kUnchanged is the trainer's (same data,
// same options).
//
// kDataProblem (issue 19): the stored faces themselves cannot give a model, and retrying will
// not help until the data change: a stored face outside kFeatureBounds (e.g. a feature near
// 1e300, which no scaling survives), or faces that coincide so that r = auto is 0 (or too few
// used faces for n witnesses). Its reason is plain language, without status codes, and
// ModelVersion::faces names the offending faces. kFailed is left for what is not a property of
// the data (a damaged aggregate row, an exception): the service's fault, worth retrying.
enum class TrainOutcome {
  kPublished,      // a new version
  kUnchanged,      // the data and options fingerprint equals the serving model's
  kInsignificant,  // no k in [2, k_max] qualified
  kNoData,         // no faces are stored yet
  kDataProblem,    // the stored faces cannot give a model (see above); reason + faces say why
  kFailed,         // an error (the reason says which)
  kCancelled,      // stopped by its `cancelled` (a shutdown); nothing to publish, nothing wrong
};
// "published", "unchanged", "insignificant", "no_data", "data_problem", "failed",
// "cancelled" (logs, JSON, metric labels).
std::string_view TrainOutcomeName(TrainOutcome outcome);

// Everything in the configuration that changes the trained model.
struct TrainModelOptions {
  SuppressionOptions suppression;
  RebinOptions rebin;
  PvlOptions pvl;  // defaults of the published model (r unset = auto)
  ScalingMethod scaling = ScalingMethod::kMinMax;
  PerceptionFitOptions perception;  // the GP fit (DESIGN §11)
  // Off: no perception model is fitted, and the version publishes without one, as when the
  // fit fails (its document says why). For tools and tests that measure PVL alone: measured
  // at 2,000 simulated faces, the perception model's region covers and estimates are nearly
  // all of a training (Release, retrain_bench BM_TrainPerception/2000/4: 19-35 s with it on,
  // on 2 cores; 63.7 s before their posterior sd was batched, issue 13).
  bool fit_perception = true;
  double min_confidence = kDefaultMinConfidence;  // c of the report's defaults, in [0, 1)

  Status Validate() const;
  // A stable text of every field above: equal options <=> equal fingerprints.
  std::string Fingerprint() const;
};

// The identity of the version a run would publish, decided by the caller.
struct ModelStamp {
  std::int64_t version = 1;
  std::string created_at;   // RFC 3339
  std::string fingerprint;  // ModelFingerprint(snapshot, options)
};

// At most this many face ids are listed with a data problem (the count says how many).
inline constexpr std::size_t kMaxProblemFaces = 20;

struct ModelVersion {
  TrainOutcome outcome = TrainOutcome::kFailed;
  std::string reason;  // why not kPublished; empty when kPublished
  // kDataProblem: the offending faces, by id (at most kMaxProblemFaces), and how many there
  // are in all.
  std::vector<std::string> faces;
  std::int64_t faces_total = 0;
  std::vector<KRejection> rejected_k;
  std::shared_ptr<const Model> model;  // set iff kPublished (its json() is the document)
  std::vector<PvlLevelReport> levels;  // kPublished: one report per bin, index order
};

// The fingerprint of the model `snapshot` and `options` train: equal for equal input.
std::string ModelFingerprint(const storage::TrainingSnapshot& snapshot,
                             const TrainModelOptions& options);

// Trains on `snapshot` (faces ordered by id). Never throws: a stored face outside
// kFeatureBounds and coinciding faces are a kDataProblem; every other error, including an
// exception from below, is a kFailed with the reason. `cancelled`, when given, is asked
// between the stages (rebinning, the perception fit, and inside Model::Create); once it
// answers true the run ends with kCancelled within a fraction of a second.
ModelVersion TrainModel(const storage::TrainingSnapshot& snapshot, const TrainModelOptions& options,
                        const ModelStamp& stamp, const std::function<bool()>& cancelled = nullptr);

}  // namespace smiled::server

#endif  // SMILED_SERVER_MODEL_TRAIN_MODEL_H_
