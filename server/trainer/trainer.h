// server/trainer/trainer.h — turns the stored survey into published model versions
// (DESIGN §1): snapshot of per-face aggregates → suppression (pending, se outliers) →
// rebinning (optimal partition + ANOVA + Tukey–Kramer) → PVL per bin → a model document,
// persisted, then published by an atomic swap of a shared_ptr<const Model>.
//
// Training runs on the debouncer's thread after ingest (NotifyIngest) or synchronously for
// POST /v1/model/retrain (RetrainNow); one training at a time (train_mu_), never holding a
// lock that ingest or generation need. A failed or insignificant training keeps the
// previous model and is reported in status() and the metrics.
//
// A replica (DESIGN §10) uses a Trainer without a database: it never trains, models
// arrive through PublishSnapshot, and Version() asks the VersionSource for versions it
// does not hold.
//
// Thread-safety: every public method may be called from any thread, except
// SetVersionSource (before serving).
#ifndef SMILED_SERVER_TRAINER_TRAINER_H_
#define SMILED_SERVER_TRAINER_TRAINER_H_

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "server/model/model.h"
#include "server/storage/store.h"
#include "server/trainer/debouncer.h"
#include "smiled/binning.h"
#include "smiled/pvl.h"
#include "smiled/scaling.h"
#include "smiled/stats.h"

namespace smiled::server {

class Metrics;
class Counter;
class Gauge;
class Histogram;

struct TrainerOptions {
  SuppressionOptions suppression;
  RebinOptions rebin;
  PvlOptions pvl;  // defaults of the published model (r unset = auto)
  ScalingMethod scaling = ScalingMethod::kMinMax;
  Debouncer::Options debounce;
  // Versions other than the current one kept loaded for `model_version` pinning.
  std::size_t pinned_cache = 8;

  Status Validate() const;
};

// One training run, as GET /v1/model "training.last_attempt" reports it.
struct TrainingAttempt {
  std::string started_at;
  std::string finished_at;
  double duration_seconds = 0.0;
  std::string trigger;       // "ingest", "manual", "startup"
  std::string outcome;       // "published", "unchanged", "insignificant", "failed"
  std::int64_t version = 0;  // published (or still served) version; 0 = none
  std::string reason;        // why not published; empty when published
  std::vector<KRejection> rejected_k;
};

struct TrainingStatus {
  std::string state;  // "idle", "scheduled", "running"
  std::int64_t serving_version = 0;
  std::optional<TrainingAttempt> last_attempt;
  std::string last_published_at;
};

// The status of one face as GET /v1/faces reports it.
struct FaceState {
  FaceStatus status = FaceStatus::kPending;
  SuppressionReason reason = SuppressionReason::kTooFewResponses;
  std::optional<std::string> bin;  // label in the current model, when used there
};

class Trainer {
 public:
  Trainer(storage::Store& store, TrainerOptions options, std::shared_ptr<Metrics> metrics);
  // No database: a replica's model holder. RetrainNow answers "failed", NotifyIngest and
  // RestoreLatest do nothing.
  Trainer(TrainerOptions options, std::shared_ptr<Metrics> metrics);
  ~Trainer();  // Stop()
  Trainer(const Trainer&) = delete;
  Trainer& operator=(const Trainer&) = delete;

  // Serves the newest persisted version, if any, without retraining (DESIGN §7). A stored
  // document that does not rebuild is logged and skipped for the next older one.
  Status RestoreLatest();

  // Serves `model` (a snapshot fetched from the primary) unless it is the version already
  // served; never persists it. Null is ignored.
  void PublishSnapshot(std::shared_ptr<const Model> model);

  // The document text of a persisted version, for a trainer without a database.
  // Errors: NotFound for an unknown version; Unavailable when it cannot be fetched.
  using VersionSource = std::function<Result<std::string>(std::int64_t version)>;
  void SetVersionSource(VersionSource source);

  // New responses were committed: schedule a debounced retrain.
  void NotifyIngest();

  // Trains now (waits for a training in progress first) and returns what happened.
  // `force` retrains even when the data have not changed since the current model.
  TrainingAttempt RetrainNow(const std::string& trigger, bool force = false);

  // The published model, or null before the first one.
  std::shared_ptr<const Model> Current() const;

  // A persisted version (the current one, a cached one, or loaded from storage or the
  // VersionSource).
  // Errors: NotFound for an unknown version; DataLoss if it does not rebuild.
  Result<std::shared_ptr<const Model>> Version(std::int64_t version);

  TrainingStatus status() const;

  // Statuses of `faces` under the current options and bins of the current model.
  Result<std::vector<FaceState>> FaceStates(
      const std::vector<storage::FaceWithAggregate>& faces) const;

  const TrainerOptions& options() const { return options_; }

  // Stops the background thread (a training in progress finishes first).
  void Stop();

 private:
  Trainer(storage::Store* store, TrainerOptions options, std::shared_ptr<Metrics> metrics);
  TrainingAttempt Train(const std::string& trigger, bool force);
  void Publish(std::shared_ptr<const Model> model);
  std::string OptionsFingerprint() const;

  storage::Store* const store_;  // null on a replica
  VersionSource source_;         // set before serving; used only when store_ is null
  const TrainerOptions options_;
  std::shared_ptr<Metrics> metrics_;

  std::mutex train_mu_;  // one training at a time; held for a whole Train()

  std::atomic<std::shared_ptr<const Model>> current_;
  std::atomic<bool> scheduled_{false};
  std::atomic<bool> running_{false};

  mutable std::mutex mu_;
  std::optional<TrainingAttempt> last_attempt_;                  // GUARDED_BY(mu_)
  std::string last_published_at_;                                // GUARDED_BY(mu_)
  std::map<std::int64_t, std::shared_ptr<const Model>> pinned_;  // GUARDED_BY(mu_)

  Counter* retrains_ok_ = nullptr;
  Counter* retrains_failed_ = nullptr;
  Counter* retrains_insignificant_ = nullptr;
  Counter* retrains_unchanged_ = nullptr;
  Histogram* retrain_seconds_ = nullptr;
  Gauge* model_version_ = nullptr;

  std::unique_ptr<Debouncer> debouncer_;  // last: its thread calls Train()
};

}  // namespace smiled::server

#endif  // SMILED_SERVER_TRAINER_TRAINER_H_
