#include "server/trainer/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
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
using Clock = std::chrono::steady_clock;

std::string NowRfc3339() { return storage::FormatRfc3339(std::chrono::system_clock::now()); }

// JSON numbers must be finite; NaN/inf become null.
json Number(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json RejectionJson(const KRejection& r, const std::vector<std::string>& labels_for_k) {
  json j = {{"k", r.k}, {"detail", r.message}};
  switch (r.cause) {
    case RejectionCause::kTooFewDistinctMeans:
      j["reason"] = "too_few_faces";
      break;
    case RejectionCause::kTestUndefined:
      j["reason"] = "empty_bin";
      break;
    case RejectionCause::kAnovaNotSignificant:
      j["reason"] = "anova_not_significant";
      break;
    case RejectionCause::kAdjacentPairNotSignificant:
      j["reason"] = "posthoc_not_significant";
      break;
  }
  if (r.anova_p && std::isfinite(*r.anova_p)) j["p"] = *r.anova_p;
  (void)labels_for_k;
  return j;
}

json AttemptJson(const TrainingAttempt& a) {
  json rejected = json::array();
  for (const KRejection& r : a.rejected_k) rejected.push_back(RejectionJson(r, {}));
  return {{"started_at", a.started_at},
          {"finished_at", a.finished_at},
          {"duration_seconds", a.duration_seconds},
          {"trigger", a.trigger},
          {"outcome", a.outcome},
          {"version", a.version > 0 ? json(a.version) : json(nullptr)},
          {"reason", a.reason.empty() ? json(nullptr) : json(a.reason)},
          {"rejected_k", rejected}};
}

}  // namespace

Status TrainerOptions::Validate() const {
  if (Status s = suppression.Validate(); !s.ok()) return s;
  if (Status s = rebin.Validate(); !s.ok()) return s;
  if (Status s = pvl.Validate(); !s.ok()) return s;
  return Status::Ok();
}

Trainer::Trainer(storage::Store& store, TrainerOptions options, std::shared_ptr<Metrics> metrics)
    : Trainer(&store, std::move(options), std::move(metrics)) {}

Trainer::Trainer(TrainerOptions options, std::shared_ptr<Metrics> metrics)
    : Trainer(nullptr, std::move(options), std::move(metrics)) {}

Trainer::Trainer(storage::Store* store, TrainerOptions options, std::shared_ptr<Metrics> metrics)
    : store_(store), options_(std::move(options)), metrics_(std::move(metrics)) {
  if (metrics_) {
    const char* help = "Trainings by outcome";
    retrains_ok_ = &metrics_->GetCounter("smiled_retrains_total", help, {{"outcome", "published"}});
    retrains_failed_ =
        &metrics_->GetCounter("smiled_retrains_total", help, {{"outcome", "failed"}});
    retrains_insignificant_ =
        &metrics_->GetCounter("smiled_retrains_total", help, {{"outcome", "insignificant"}});
    retrains_unchanged_ =
        &metrics_->GetCounter("smiled_retrains_total", help, {{"outcome", "unchanged"}});
    retrain_seconds_ =
        &metrics_->GetHistogram("smiled_retrain_duration_seconds", "Wall time of a training", {},
                                Metrics::ExponentialBuckets(0.001, 2, 16));
    model_version_ = &metrics_->GetGauge("smiled_model_version", "Published model version");
  }
  if (!store_) return;  // a replica never trains
  debouncer_ = std::make_unique<Debouncer>(options_.debounce, [this] {
    scheduled_ = false;
    Train("ingest", /*force=*/false);
  });
}

Trainer::~Trainer() { Stop(); }

void Trainer::Stop() {
  if (debouncer_) debouncer_->Stop();
}

std::shared_ptr<const Model> Trainer::Current() const { return current_.load(); }

void Trainer::Publish(std::shared_ptr<const Model> model) {
  if (model_version_) model_version_->Set(static_cast<double>(model->version()));
  {
    std::lock_guard lock(mu_);
    last_published_at_ = model->created_at();
    pinned_[model->version()] = model;
    while (pinned_.size() > options_.pinned_cache + 1) pinned_.erase(pinned_.begin());
  }
  current_.store(std::move(model));
}

void Trainer::PublishSnapshot(std::shared_ptr<const Model> model) {
  if (!model) return;
  if (const auto current = current_.load(); current && current->version() == model->version()) {
    return;
  }
  Publish(std::move(model));
}

void Trainer::SetVersionSource(VersionSource source) { source_ = std::move(source); }

Status Trainer::RestoreLatest() {
  if (!store_) return Status::Ok();
  auto versions = store_->ListModels();
  if (!versions) return versions.error();
  for (auto it = versions->rbegin(); it != versions->rend(); ++it) {
    auto model = Version(it->version);
    if (model) {
      Publish(*model);
      spdlog::info("serving persisted model version {} (created {})", (*model)->version(),
                   (*model)->created_at());
      return Status::Ok();
    }
    spdlog::error("persisted model version {} does not rebuild, skipped: {}", it->version,
                  model.error().ToString());
  }
  return Status::Ok();
}

Result<std::shared_ptr<const Model>> Trainer::Version(std::int64_t version) {
  {
    std::lock_guard lock(mu_);
    if (auto it = pinned_.find(version); it != pinned_.end()) return it->second;
  }
  std::string text;
  if (store_) {
    auto record = store_->GetModel(version);
    if (!record) return Unexpected(record.error());
    text = std::move(record->json);
  } else {
    if (!source_) {
      return Unexpected(Status::NotFound(fmt::format("no model version {}", version)));
    }
    auto fetched = source_(version);
    if (!fetched) return Unexpected(fetched.error());
    text = std::move(*fetched);
  }
  auto doc = ParseModelDocument(std::move(text));
  if (!doc) return Unexpected(doc.error());
  auto model = Model::Create(std::move(*doc));
  if (!model) {
    return Unexpected(Status::DataLoss(
        fmt::format("model version {} does not rebuild: {}", version, model.error().ToString())));
  }
  std::lock_guard lock(mu_);
  pinned_[version] = *model;
  // Keep the current version plus the most recently loaded others.
  const auto current = current_.load();
  while (pinned_.size() > options_.pinned_cache + 1) {
    auto victim = pinned_.begin();
    if (current && victim->first == current->version()) ++victim;
    if (victim == pinned_.end()) break;
    pinned_.erase(victim);
  }
  return *model;
}

void Trainer::NotifyIngest() {
  if (!debouncer_) return;
  scheduled_ = true;
  debouncer_->Notify();
}

TrainingAttempt Trainer::RetrainNow(const std::string& trigger, bool force) {
  return Train(trigger, force);
}

TrainingStatus Trainer::status() const {
  TrainingStatus s;
  s.state = running_ ? "running" : scheduled_ ? "scheduled" : "idle";
  const auto current = current_.load();
  s.serving_version = current ? current->version() : 0;
  std::lock_guard lock(mu_);
  s.last_attempt = last_attempt_;
  s.last_published_at = last_published_at_;
  return s;
}

std::string Trainer::OptionsFingerprint() const {
  // Everything in the options that changes the trained model: a restart with other
  // settings retrains even though the data are the same.
  std::string labels;
  for (const auto& [k, names] : options_.rebin.labels) {
    labels += std::to_string(k) + ":";
    for (const auto& n : names) labels += n + ",";
  }
  return fmt::format(
      "min={} se={} fence={:a} kmax={} alpha={:a} anova={} posthoc={} "
      "labels={} m={} n={} t={:a} r={} rf={:a} scaling={}",
      options_.suppression.min_responses, options_.suppression.exclude_se_outliers,
      options_.suppression.fence_multiplier, options_.rebin.k_max, options_.rebin.alpha,
      AnovaMethodName(options_.rebin.anova), PosthocMethodName(options_.rebin.posthoc), labels,
      options_.pvl.m, options_.pvl.n, options_.pvl.t,
      options_.pvl.r ? fmt::format("{:a}", *options_.pvl.r) : "auto", options_.pvl.r_auto_factor,
      ScalingMethodName(options_.scaling));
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
  auto verdicts = Suppress(aggregates, options_.suppression);
  if (!verdicts) return Unexpected(verdicts.error());
  std::map<std::string, std::string> bin_of;
  if (const auto model = current_.load()) {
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

TrainingAttempt Trainer::Train(const std::string& trigger, bool force) {
  std::lock_guard train_lock(train_mu_);
  running_ = true;
  const auto t0 = Clock::now();
  TrainingAttempt attempt;
  attempt.started_at = NowRfc3339();
  attempt.trigger = trigger;
  const auto previous = current_.load();
  attempt.version = previous ? previous->version() : 0;

  auto finish = [&](std::string outcome, std::string reason) {
    attempt.outcome = std::move(outcome);
    attempt.reason = std::move(reason);
    attempt.finished_at = NowRfc3339();
    attempt.duration_seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    if (retrain_seconds_) retrain_seconds_->Observe(attempt.duration_seconds);
    Counter* c = attempt.outcome == "published"       ? retrains_ok_
                 : attempt.outcome == "unchanged"     ? retrains_unchanged_
                 : attempt.outcome == "insignificant" ? retrains_insignificant_
                                                      : retrains_failed_;
    if (c) c->Inc();
    if (attempt.outcome == "failed") {
      spdlog::error("training ({}) failed: {}", trigger, attempt.reason);
    } else if (attempt.outcome == "insignificant") {
      spdlog::warn("training ({}) published nothing: {}", trigger, attempt.reason);
    } else {
      spdlog::info("training ({}): {} version {} in {:.3f} s", trigger, attempt.outcome,
                   attempt.version, attempt.duration_seconds);
    }
    {
      std::lock_guard lock(mu_);
      last_attempt_ = attempt;
    }
    running_ = false;
    return attempt;
  };

  if (!store_)
    return finish("failed", "this instance is a replica: it has no database to train on");
  try {
    auto snapshot = store_->ReadTrainingSnapshot();
    if (!snapshot) return finish("failed", snapshot.error().ToString());
    const std::string fingerprint =
        fmt::format("{}|{}", snapshot->fingerprint, StableHash(OptionsFingerprint()));
    if (!force && previous && previous->fingerprint() == fingerprint) {
      return finish("unchanged", "");
    }

    // DESIGN §3: aggregates → pending / excluded / used.
    std::vector<FaceAggregate> aggregates;
    aggregates.reserve(snapshot->faces.size());
    for (const auto& f : snapshot->faces) {
      auto agg = f.aggregate.ToAggregate();
      if (!agg) return finish("failed", "face " + f.face.id + ": " + agg.error().ToString());
      aggregates.push_back({f.face.id, *agg});
    }
    auto verdicts = Suppress(aggregates, options_.suppression);
    if (!verdicts) return finish("failed", verdicts.error().ToString());
    if (snapshot->faces.empty()) return finish("insignificant", "no faces are stored yet");

    // The scaling is fitted to the whole stimulus set (its bounding box), DESIGN §2.
    Eigen::MatrixXd stimuli(static_cast<Eigen::Index>(snapshot->faces.size()), 3);
    for (std::size_t i = 0; i < snapshot->faces.size(); ++i) {
      const auto& f = snapshot->faces[i].face.features;
      const auto row = static_cast<Eigen::Index>(i);
      stimuli.row(row) = f.transpose();
    }
    auto scaling = Scaling::Fit(options_.scaling, stimuli);
    if (!scaling) return finish("failed", scaling.error().ToString());

    std::vector<FaceMean> means;
    std::map<std::string, std::size_t> row_of;
    for (std::size_t i = 0; i < verdicts->faces.size(); ++i) {
      if (verdicts->faces[i].status != FaceStatus::kUsed) continue;
      means.push_back({verdicts->faces[i].id, verdicts->faces[i].mean});
      row_of[verdicts->faces[i].id] = i;
    }
    auto rebin = Rebin(means, options_.rebin);
    if (!rebin) return finish("failed", rebin.error().ToString());
    attempt.rejected_k = rebin->rejected;
    if (rebin->k == 0) {
      return finish("insignificant",
                    fmt::format("no k in [2, {}] is significant at alpha={}: {}",
                                options_.rebin.k_max, options_.rebin.alpha, rebin->reason));
    }

    // The model document (DESIGN §6 GET /v1/model).
    ModelDocument doc;
    auto latest = store_->LatestModel();
    if (!latest) return finish("failed", latest.error().ToString());
    doc.version = *latest ? (*latest)->version + 1 : 1;
    doc.created_at = NowRfc3339();
    doc.fingerprint = fingerprint;
    doc.scaling = *scaling;
    doc.pvl_defaults = options_.pvl;
    json bins = json::array();
    for (const Bin& b : rebin->bins) {
      doc.labels.push_back(b.label);
      bins.push_back({{"index", b.index},
                      {"label", b.label},
                      {"lower", b.lower},
                      {"upper", b.upper},
                      {"mean", b.mean},
                      {"faces", b.face_ids}});
      for (const std::string& id : b.face_ids) {
        const auto& f = snapshot->faces[row_of.at(id)];
        ModelFace mf;
        mf.id = id;
        for (int k = 0; k < 3; ++k) mf.features[k] = f.face.features[k];
        mf.mean = verdicts->faces[row_of.at(id)].mean;
        mf.bin = static_cast<int>(b.index);
        doc.faces.push_back(std::move(mf));
      }
    }
    std::sort(doc.faces.begin(), doc.faces.end(),
              [](const ModelFace& a, const ModelFace& b) { return a.id < b.id; });

    // PVL reports per level (the classifiers are rebuilt identically by Model::Create).
    PvlDataset dataset;
    dataset.features.resize(static_cast<Eigen::Index>(doc.faces.size()), 3);
    for (std::size_t i = 0; i < doc.faces.size(); ++i) {
      dataset.ids.push_back(doc.faces[i].id);
      dataset.labels.push_back(doc.faces[i].bin);
      for (int j = 0; j < 3; ++j) {
        dataset.features(static_cast<Eigen::Index>(i), j) = doc.faces[i].features[j];
      }
    }
    dataset.num_levels = static_cast<int>(doc.labels.size());
    dataset.scaling = *scaling;
    auto data = PvlData::Create(std::move(dataset));
    if (!data) return finish("failed", data.error().ToString());
    json levels = json::object();
    PvlParams defaults;
    for (int level = 0; level < data->num_levels(); ++level) {
      auto classifier = PvlClassifier::Train(*data, level, options_.pvl);
      if (!classifier) return finish("failed", classifier.error().ToString());
      const PvlLevelReport& r = classifier->report();
      defaults = classifier->params();
      json margins = json::array();
      for (double m : r.margins) margins.push_back(Number(m));
      levels[doc.labels[static_cast<std::size_t>(level)]] = {{"index", level},
                                                             {"positives", r.positives},
                                                             {"kept", r.kept},
                                                             {"margins", margins},
                                                             {"negatives", r.negatives}};
    }

    json excluded = json::array();
    for (const FaceVerdict& v : verdicts->faces) {
      if (v.status != FaceStatus::kExcluded) continue;
      json e = {{"id", v.id}, {"reason", std::string(SuppressionReasonName(v.reason))}};
      if (v.se) e["se"] = *v.se;
      excluded.push_back(std::move(e));
    }
    json pairs = json::array();
    for (const BinPair& p : rebin->pairs) {
      pairs.push_back({{"a", p.a},
                       {"b", p.b},
                       {"diff", -p.comparison.diff},  // mean(b) - mean(a), a below b
                       {"q", p.comparison.q},
                       {"p_adj", p.comparison.p_adj},
                       {"significant", p.comparison.significant},
                       {"adjacent", p.comparison.b == p.comparison.a + 1}});
    }
    const AnovaTable& anova = *rebin->anova;
    json training_set = json::array();
    for (const ModelFace& f : doc.faces) {
      training_set.push_back({{"id", f.id},
                              {"bin", f.bin},
                              {"mean", f.mean},
                              {"features", FeaturesToJson(f.features)}});
    }
    json rejected = json::array();
    for (const KRejection& r : rebin->rejected) rejected.push_back(RejectionJson(r, {}));
    json document = {
        {"version", doc.version},
        {"created_at", doc.created_at},
        {"fingerprint", doc.fingerprint},
        {"k", rebin->k},
        {"k_max", options_.rebin.k_max},
        {"alpha", options_.rebin.alpha},
        {"min_responses", options_.suppression.min_responses},
        {"data",
         {{"faces", snapshot->faces.size()},
          {"used", verdicts->used},
          {"pending", verdicts->pending},
          {"excluded", verdicts->excluded},
          {"responses", snapshot->responses}}},
        {"scaling", ScalingToJson(*scaling)},
        {"bins", bins},
        {"anova",
         {{"method", std::string(AnovaMethodName(anova.method))},
          {"ss_between", anova.ss_between},
          {"ss_within", anova.ss_within},
          {"df_between", anova.df_between},
          {"df_within", anova.df_within},
          {"ms_between", anova.ms_between},
          {"ms_within", anova.ms_within},
          {"f", Number(anova.f)},
          {"p", anova.p}}},
        {"posthoc",
         {{"method", std::string(PosthocMethodName(options_.rebin.posthoc))},
          {"alpha", options_.rebin.alpha},
          {"pairs", pairs}}},
        {"rejected_k", rejected},
        {"excluded", excluded},
        {"pvl",
         {{"defaults",
           {{"m", defaults.m},
            {"r", defaults.r},
            {"r_rule", options_.pvl.r ? "fixed" : "auto"},
            {"r_auto_factor", options_.pvl.r_auto_factor},
            {"n", defaults.n},
            {"t", defaults.t}}},
          {"levels", levels}}},
        {"training_set", training_set},
    };
    doc.json = document.dump();

    auto model = Model::Create(std::move(doc));
    if (!model) return finish("failed", model.error().ToString());
    storage::ModelRecord record;
    record.version = (*model)->version();
    record.created_at = (*model)->created_at();
    record.fingerprint = (*model)->fingerprint();
    record.json = (*model)->json();
    auto saved = store_->SaveModel(std::move(record));
    if (!saved) return finish("failed", saved.error().ToString());
    Publish(*model);
    attempt.version = (*model)->version();
    return finish("published", "");
  } catch (const std::exception& e) {
    // Core and storage report errors as Status; this is a last line of defence (e.g.
    // bad_alloc) so the trainer thread never dies.
    return finish("failed", std::string("internal error: ") + e.what());
  }
}

json TrainingStatusToJson(const TrainingStatus& s) {
  return {{"state", s.state},
          {"serving_version", s.serving_version > 0 ? json(s.serving_version) : json(nullptr)},
          {"last_attempt", s.last_attempt ? AttemptJson(*s.last_attempt) : json(nullptr)},
          {"last_published_at",
           s.last_published_at.empty() ? json(nullptr) : json(s.last_published_at)}};
}

}  // namespace smiled::server
