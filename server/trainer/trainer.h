// server/trainer/trainer.h — turns the stored survey into published model versions
// (DESIGN §1) on a primary: debounces ingest notifications, reads a training snapshot,
// calls TrainModel (server/model/train_model.h: the training itself, a pure function),
// persists the new version and publishes it into the ModelRegistry the routes read.
//
// Training runs on the debouncer's thread after ingest (NotifyIngest) or synchronously for
// POST /v1/model/retrain and start-up (RetrainNow); one training at a time (train_mu_),
// never holding a lock that ingest or generation need. A training that fails (for any
// reason, an exception included) or finds no significant k keeps the previous model
// serving; it is logged, counted (smiled_retrains_total{outcome}), and reported by status()
// and degraded() (GET /readyz "degraded", smiled_model_degraded) until a training succeeds.
// A shutdown cancels a training in progress (Cancel, Stop): it ends kCancelled, which is
// logged and counted but does not degrade.
// A failure is logged as an error; an insignificant survey or a data problem (a property of
// the stored faces, TrainOutcome::kDataProblem) as a warning: nothing is broken.
//
// Thread-safety: every public method may be called from any thread.
#ifndef SMILED_SERVER_TRAINER_TRAINER_H_
#define SMILED_SERVER_TRAINER_TRAINER_H_

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "server/model/clock.h"
#include "server/model/model_registry.h"
#include "server/model/train_model.h"
#include "server/storage/store.h"
#include "server/trainer/debouncer.h"
#include "smiled/binning.h"
#include "smiled/stats.h"

namespace smiled::server {

class Metrics;
class Counter;
class Gauge;
class Histogram;

struct TrainerOptions {
  TrainModelOptions model;
  Debouncer::Options debounce;

  Status Validate() const;
};

// One training run, as GET /v1/model "training.last_attempt" reports it.
struct TrainingAttempt {
  std::string started_at;
  std::string finished_at;
  double duration_seconds = 0.0;
  std::string trigger;  // "ingest", "manual", "startup"
  TrainOutcome outcome = TrainOutcome::kFailed;
  std::int64_t version = 0;  // published (or still served) version; 0 = none
  std::string reason;        // why not published; empty when published or unchanged
  std::vector<KRejection> rejected_k;
  // kDataProblem: the offending faces (at most kMaxProblemFaces) and their count.
  std::vector<std::string> faces;
  std::int64_t faces_total = 0;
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
  // `store` and `models` must outlive the trainer; `metrics` may be null.
  Trainer(storage::Store& store, ModelRegistry& models, TrainerOptions options,
          std::shared_ptr<Metrics> metrics, WallClock clock = SystemClock());
  ~Trainer();  // Stop()
  Trainer(const Trainer&) = delete;
  Trainer& operator=(const Trainer&) = delete;

  // Publishes the newest persisted version, if any, without retraining (DESIGN §7). A
  // stored document that does not rebuild is logged and skipped for the next older one.
  // After Cancel() (a shutdown during the rebuild) it publishes nothing and returns Ok.
  Status RestoreLatest();

  // New responses were committed: schedule a debounced retrain.
  void NotifyIngest();

  // Trains now (waits for a training in progress first) and returns what happened.
  // `force` retrains even when the data have not changed since the current model.
  TrainingAttempt RetrainNow(const std::string& trigger, bool force = false);

  TrainingStatus status() const;

  // Why the served model is not the one the data would give: the reason of the last
  // training when it was insignificant, failed or found no data; nullopt otherwise.
  std::optional<std::string> degraded() const;

  // Statuses of `faces` under the current options and bins of the current model.
  Result<std::vector<FaceState>> FaceStates(
      const std::vector<storage::FaceWithAggregate>& faces) const;

  const TrainerOptions& options() const { return options_; }

  // Cancels a training in progress (it ends kCancelled within a fraction of a second,
  // publishing and persisting nothing) and every later one: the first step of a shutdown,
  // called before the HTTP server drains its requests (a POST /v1/model/retrain among them).
  // Does not wait.
  void Cancel();
  // Cancel(), then stops the background thread, waiting for the cancelled training.
  void Stop();

 private:
  TrainingAttempt Train(const std::string& trigger, bool force);
  ModelVersion TrainAndPersist(bool force);
  void Record(TrainingAttempt& attempt, ModelVersion result, double duration_seconds);
  std::string Now() const;

  storage::Store& store_;
  ModelRegistry& models_;
  const TrainerOptions options_;
  std::shared_ptr<Metrics> metrics_;
  const WallClock clock_;

  std::mutex train_mu_;  // one training at a time; held for a whole Train()
  std::atomic<bool> scheduled_{false};
  std::atomic<bool> running_{false};
  std::atomic<bool> cancelled_{false};  // Cancel(): every training from now on stops

  mutable std::mutex mu_;
  std::optional<TrainingAttempt> last_attempt_;  // GUARDED_BY(mu_)

  Histogram* retrain_seconds_ = nullptr;
  Gauge* degraded_ = nullptr;

  std::unique_ptr<Debouncer> debouncer_;  // last: its thread calls Train()
};

// The primary's VersionLoader: the persisted document of a version in `store` (which must
// outlive the loader).
ModelRegistry::VersionLoader StoreVersionLoader(storage::Store& store);

// True for the outcomes that leave the served model behind the data (insignificant,
// no data, failed).
bool IsDegradingOutcome(TrainOutcome outcome);

}  // namespace smiled::server

#endif  // SMILED_SERVER_TRAINER_TRAINER_H_
