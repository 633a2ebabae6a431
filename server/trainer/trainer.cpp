#include "server/trainer/trainer.h"

#include <algorithm>
#include <chrono>
#include <exception>
#include <map>
#include <utility>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "server/metrics/metrics.h"
#include "server/model/model_json.h"
#include "server/trainer/trainer_json.h"

namespace smiled::server {
namespace {

using nlohmann::json;

json AttemptJson(const TrainingAttempt& a) {
  json rejected = json::array();
  for (const KRejection& r : a.rejected_k) rejected.push_back(RejectionToJson(r));
  return {{"started_at", a.started_at},
          {"finished_at", a.finished_at},
          {"duration_seconds", a.duration_seconds},
          {"trigger", a.trigger},
          {"outcome", std::string(TrainOutcomeName(a.outcome))},
          {"version", a.version > 0 ? json(a.version) : json(nullptr)},
          {"reason", a.reason.empty() ? json(nullptr) : json(a.reason)},
          {"rejected_k", rejected},
          {"face_ids", a.faces},
          {"face_count", a.faces_total}};
}

constexpr TrainOutcome kOutcomes[] = {TrainOutcome::kPublished,     TrainOutcome::kUnchanged,
                                      TrainOutcome::kInsignificant, TrainOutcome::kNoData,
                                      TrainOutcome::kDataProblem,   TrainOutcome::kFailed,
                                      TrainOutcome::kCancelled};
constexpr const char* kRetrainsHelp = "Trainings by outcome";

}  // namespace

bool IsDegradingOutcome(TrainOutcome outcome) {
  return outcome != TrainOutcome::kPublished && outcome != TrainOutcome::kUnchanged &&
         outcome != TrainOutcome::kCancelled;
}

ModelRegistry::VersionLoader StoreVersionLoader(storage::Store& store) {
  return [&store](std::int64_t version) -> Result<std::string> {
    auto record = store.GetModel(version);
    if (!record) return Unexpected(record.error());
    return std::move(record->json);
  };
}

Status TrainerOptions::Validate() const { return model.Validate(); }

Trainer::Trainer(storage::Store& store, ModelRegistry& models, TrainerOptions options,
                 std::shared_ptr<Metrics> metrics, WallClock clock)
    : store_(store),
      models_(models),
      options_(std::move(options)),
      metrics_(std::move(metrics)),
      clock_(std::move(clock)) {
  if (metrics_) {
    for (TrainOutcome o : kOutcomes) {  // every series exists from the start, at 0
      metrics_->GetCounter("smiled_retrains_total", kRetrainsHelp,
                           {{"outcome", std::string(TrainOutcomeName(o))}});
    }
    retrain_seconds_ =
        &metrics_->GetHistogram("smiled_retrain_duration_seconds", "Wall time of a training", {},
                                Metrics::ExponentialBuckets(0.001, 2, 16));
    degraded_ = &metrics_->GetGauge(
        "smiled_model_degraded",
        "1 while the last training failed or found no significant k (the previous model serves)");
  }
  debouncer_ = std::make_unique<Debouncer>(options_.debounce, [this] {
    scheduled_ = false;
    Train("ingest", /*force=*/false);
  });
}

Trainer::~Trainer() { Stop(); }

void Trainer::Cancel() { cancelled_ = true; }

void Trainer::Stop() {
  Cancel();
  if (debouncer_) debouncer_->Stop();
}

std::string Trainer::Now() const { return storage::FormatRfc3339(clock_()); }

Status Trainer::RestoreLatest() {
  auto versions = store_.ListModels();
  if (!versions) return versions.error();
  for (auto it = versions->rbegin(); it != versions->rend(); ++it) {
    // A shutdown stops the rebuild (seconds at 2,000 faces): then nothing is served.
    auto model = models_.Version(it->version, [this] { return cancelled_.load(); });
    if (!model && cancelled_) return Status::Ok();
    if (model) {
      models_.Publish(*model);
      spdlog::info("serving persisted model version {} (created {})", (*model)->version(),
                   (*model)->created_at());
      return Status::Ok();
    }
    spdlog::error("persisted model version {} does not rebuild, skipped: {}", it->version,
                  model.error().ToString());
  }
  return Status::Ok();
}

void Trainer::NotifyIngest() {
  scheduled_ = true;
  debouncer_->Notify();
}

TrainingAttempt Trainer::RetrainNow(const std::string& trigger, bool force) {
  return Train(trigger, force);
}

TrainingStatus Trainer::status() const {
  TrainingStatus s;
  s.state = running_ ? "running" : scheduled_ ? "scheduled" : "idle";
  s.serving_version = models_.CurrentVersion();
  s.last_published_at = models_.last_published_at();
  std::lock_guard lock(mu_);
  s.last_attempt = last_attempt_;
  return s;
}

std::optional<std::string> Trainer::degraded() const {
  std::lock_guard lock(mu_);
  if (!last_attempt_ || !IsDegradingOutcome(last_attempt_->outcome)) return std::nullopt;
  return fmt::format("the last training ({}, {}) published nothing ({}): {}",
                     last_attempt_->trigger, last_attempt_->finished_at,
                     TrainOutcomeName(last_attempt_->outcome), last_attempt_->reason);
}

Result<std::vector<FaceState>> Trainer::FaceStates(
    const std::vector<storage::FaceWithAggregate>& faces) const {
  std::vector<FaceAggregate> aggregates;
  aggregates.reserve(faces.size());
  for (const auto& f : faces) {
    auto agg = f.aggregate.ToAggregate();
    if (!agg) return Unexpected(agg.error());
    aggregates.push_back({f.face.id, *agg});
  }
  auto verdicts = Suppress(aggregates, options_.model.suppression);
  if (!verdicts) return Unexpected(verdicts.error());
  std::map<std::string, std::string> bin_of;
  if (const auto model = models_.Current()) {
    for (const ModelFace& f : model->document().faces) {
      bin_of[f.id] = model->labels()[static_cast<std::size_t>(f.bin)];
    }
  }
  std::vector<FaceState> out(faces.size());
  for (std::size_t i = 0; i < faces.size(); ++i) {
    out[i].status = verdicts->faces[i].status;
    out[i].reason = verdicts->faces[i].reason;
    if (out[i].status == FaceStatus::kUsed) {
      if (auto it = bin_of.find(faces[i].face.id); it != bin_of.end()) out[i].bin = it->second;
    }
  }
  return out;
}

ModelVersion Trainer::TrainAndPersist(bool force) {
  ModelVersion failed;
  auto snapshot = store_.ReadTrainingSnapshot();
  if (!snapshot) {
    failed.reason = snapshot.error().ToString();
    return failed;
  }
  ModelStamp stamp;
  stamp.fingerprint = ModelFingerprint(*snapshot, options_.model);
  if (const auto previous = models_.Current();
      !force && previous && previous->fingerprint() == stamp.fingerprint) {
    ModelVersion unchanged;
    unchanged.outcome = TrainOutcome::kUnchanged;
    return unchanged;
  }
  auto latest = store_.LatestModel();
  if (!latest) {
    failed.reason = latest.error().ToString();
    return failed;
  }
  stamp.version = *latest ? (*latest)->version + 1 : 1;
  stamp.created_at = Now();
  ModelVersion trained =
      TrainModel(*snapshot, options_.model, stamp, [this] { return cancelled_.load(); });
  if (trained.outcome != TrainOutcome::kPublished) return trained;

  storage::ModelRecord record;
  record.version = trained.model->version();
  record.created_at = trained.model->created_at();
  record.fingerprint = trained.model->fingerprint();
  record.json = trained.model->json();
  if (auto saved = store_.SaveModel(std::move(record)); !saved) {
    failed.reason = saved.error().ToString();
    failed.rejected_k = std::move(trained.rejected_k);
    return failed;
  }
  models_.Publish(trained.model);
  return trained;
}

TrainingAttempt Trainer::Train(const std::string& trigger, bool force) {
  std::lock_guard train_lock(train_mu_);
  running_ = true;
  const auto t0 = clock_();
  TrainingAttempt attempt;
  attempt.started_at = storage::FormatRfc3339(t0);
  attempt.trigger = trigger;
  ModelVersion result;
  try {
    result = TrainAndPersist(force);
  } catch (const std::exception& e) {
    // TrainModel catches its own; this covers the store and publishing (e.g. bad_alloc),
    // so that neither the debouncer's thread nor a request thread ever sees an exception.
    result = ModelVersion{};
    result.reason = std::string("internal error: ") + e.what();
  } catch (...) {
    result = ModelVersion{};
    result.reason = "internal error: unknown exception";
  }
  const auto t1 = clock_();
  attempt.finished_at = storage::FormatRfc3339(t1);
  Record(attempt, std::move(result), std::max(0.0, std::chrono::duration<double>(t1 - t0).count()));
  running_ = false;
  return attempt;
}

void Trainer::Record(TrainingAttempt& attempt, ModelVersion result, double duration_seconds) {
  attempt.outcome = result.outcome;
  attempt.reason = std::move(result.reason);
  attempt.rejected_k = std::move(result.rejected_k);
  attempt.faces = std::move(result.faces);
  attempt.faces_total = result.faces_total;
  attempt.duration_seconds = duration_seconds;
  attempt.version = result.model ? result.model->version() : models_.CurrentVersion();
  const std::string_view name = TrainOutcomeName(attempt.outcome);
  if (metrics_) {
    metrics_->GetCounter("smiled_retrains_total", kRetrainsHelp, {{"outcome", std::string(name)}})
        .Inc();
  }
  if (retrain_seconds_) retrain_seconds_->Observe(duration_seconds);
  const bool degraded = IsDegradingOutcome(attempt.outcome);
  if (degraded_) degraded_->Set(degraded ? 1.0 : 0.0);
  const std::string serving = attempt.version > 0
                                  ? fmt::format("still serving version {}", attempt.version)
                                  : std::string("no model to serve");
  if (attempt.outcome == TrainOutcome::kFailed) {
    spdlog::error("training ({}) failed: {}; {}", attempt.trigger, attempt.reason, serving);
  } else if (attempt.outcome == TrainOutcome::kCancelled) {
    spdlog::info("training ({}) cancelled after {:.3f} s: {}; {}", attempt.trigger,
                 duration_seconds, attempt.reason, serving);
  } else if (degraded) {
    spdlog::warn("training ({}) published nothing ({}): {}; {}", attempt.trigger, name,
                 attempt.reason, serving);
  } else {
    spdlog::info("training ({}): {} version {} in {:.3f} s", attempt.trigger, name, attempt.version,
                 duration_seconds);
  }
  std::lock_guard lock(mu_);
  last_attempt_ = attempt;
}

json TrainingStatusToJson(const TrainingStatus& s) {
  return {{"state", s.state},
          {"serving_version", s.serving_version > 0 ? json(s.serving_version) : json(nullptr)},
          {"last_attempt", s.last_attempt ? AttemptJson(*s.last_attempt) : json(nullptr)},
          {"last_published_at",
           s.last_published_at.empty() ? json(nullptr) : json(s.last_published_at)}};
}

}  // namespace smiled::server
