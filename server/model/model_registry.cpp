#include "server/model/model_registry.h"

#include <utility>

#include <fmt/format.h>

#include "server/metrics/metrics.h"
#include "server/model/model_json.h"

namespace smiled::server {

ModelRegistry::ModelRegistry(ModelRegistryOptions options, VersionLoader loader,
                             std::shared_ptr<Metrics> metrics)
    : options_(options), loader_(std::move(loader)), metrics_(std::move(metrics)) {
  if (metrics_) {
    version_gauge_ = &metrics_->GetGauge("smiled_model_version", "Published model version");
  }
}

bool ModelRegistry::Publish(std::shared_ptr<const Model> model) {
  if (!model) return false;
  std::lock_guard lock(mu_);  // serialises publishers; readers of current_ never wait
  if (const auto current = current_.load(); current && current->version() == model->version()) {
    return false;
  }
  last_published_at_ = model->created_at();
  pinned_[model->version()] = model;
  const std::int64_t version = model->version();
  current_.store(std::move(model));
  TrimLocked(version);
  if (version_gauge_) version_gauge_->Set(static_cast<double>(version));
  return true;
}

void ModelRegistry::ReplaceAll(std::shared_ptr<const Model> model) {
  if (!model) return;
  std::lock_guard lock(mu_);
  ++generation_;
  pinned_.clear();
  last_published_at_ = model->created_at();
  const std::int64_t version = model->version();
  pinned_[version] = model;
  current_.store(std::move(model));
  if (version_gauge_) version_gauge_->Set(static_cast<double>(version));
}

std::shared_ptr<const Model> ModelRegistry::Current() const { return current_.load(); }

std::int64_t ModelRegistry::CurrentVersion() const {
  const auto current = current_.load();
  return current ? current->version() : 0;
}

std::string ModelRegistry::last_published_at() const {
  std::lock_guard lock(mu_);
  return last_published_at_;
}

void ModelRegistry::TrimLocked(std::int64_t keep) {
  // The lowest versions go first, never `keep` (just added) or the current one.
  const std::int64_t current = CurrentVersion();
  while (pinned_.size() > options_.pinned_cache + 1) {
    auto victim = pinned_.begin();
    while (victim != pinned_.end() && (victim->first == keep || victim->first == current)) {
      ++victim;
    }
    if (victim == pinned_.end()) break;
    pinned_.erase(victim);
  }
}

Result<std::shared_ptr<const Model>> ModelRegistry::Version(
    std::int64_t version, const std::function<bool()>& cancelled) {
  if (const auto current = current_.load(); current && current->version() == version) {
    return current;
  }
  std::uint64_t generation = 0;
  {
    std::lock_guard lock(mu_);
    if (auto it = pinned_.find(version); it != pinned_.end()) return it->second;
    generation = generation_;
  }
  if (!loader_) return Unexpected(Status::NotFound(fmt::format("no model version {}", version)));
  auto text = loader_(version);  // outside the lock: may read a disk or the network
  if (!text) return Unexpected(text.error());
  auto doc = ParseModelDocument(std::move(*text));
  if (!doc) return Unexpected(doc.error());
  auto model = Model::Create(std::move(*doc), nullptr, cancelled);
  if (!model && cancelled && cancelled()) {
    return Unexpected(
        Status::Unavailable(fmt::format("cancelled: model version {} was not rebuilt", version)));
  }
  if (!model) {
    return Unexpected(Status::DataLoss(
        fmt::format("model version {} does not rebuild: {}", version, model.error().ToString())));
  }
  std::lock_guard lock(mu_);
  if (generation != generation_) {
    return Unexpected(Status::Unavailable(
        fmt::format("the versions held were replaced while version {} loaded", version)));
  }
  auto [it, inserted] = pinned_.emplace(version, *model);
  if (inserted) TrimLocked(version);
  return it->second;
}

}  // namespace smiled::server
