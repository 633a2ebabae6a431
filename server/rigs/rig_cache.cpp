#include "server/rigs/rig_cache.h"

#include <utility>

#include <fmt/format.h>

#include "server/metrics/metrics.h"
#include "server/model/model_json.h"
#include "smiled/rig_io.h"

namespace smiled::server {
namespace {

std::size_t EstimateBytes(const Rig& rig) {
  const std::size_t columns = rig.blendshapes.size() + rig.correctives.size() + 1;
  std::size_t names = 0;
  for (const Blendshape& b : rig.blendshapes) names += b.name.size() + b.source_name.size();
  for (const std::string& p : rig.points) names += p.size();
  return rig.points.size() * columns * 3 * sizeof(double) + names + 256;
}

}  // namespace

RigCache::RigCache(storage::Store& store, std::shared_ptr<Metrics> metrics, RigCacheOptions options)
    : store_(store), options_(options), cached_(std::make_shared<std::atomic<std::size_t>>(0)) {
  if (metrics) {
    metrics->SetGaugeCallback("smiled_rigs_cached", "Rigs parsed and held in the rig cache", {},
                              [cached = cached_] { return static_cast<double>(cached->load()); });
  }
}

std::string RigCache::RigId(std::string_view format, std::string_view compact_json) {
  std::string text;
  text.reserve(format.size() + 1 + compact_json.size());
  text.append(format).append("\n").append(compact_json);
  return "rig_" + StableHash(text);
}

Result<std::shared_ptr<const RegisteredRig>> RigCache::Build(const storage::Rig& record) {
  Result<Rig> parsed = ParseCompactRig(record.data);
  if (!parsed) {
    return Unexpected(Status::DataLoss(
        fmt::format("stored rig '{}' does not parse: {}", record.id, parsed.error().ToString())));
  }
  auto out = std::make_shared<RegisteredRig>();
  out->id = record.id;
  out->name = record.name;
  out->format = record.format;
  out->created_at = record.created_at;
  const Eigen::VectorXd zero =
      Eigen::VectorXd::Zero(static_cast<Eigen::Index>(parsed->blendshapes.size()));
  Result<FeatureVector> neutral = RigFeatures(*parsed, zero);
  if (!neutral) {
    return Unexpected(Status::InvalidArgument(
        "the neutral face has no features: " + neutral.error().message(), "control_points"));
  }
  out->neutral = *neutral;
  out->rig = std::make_shared<const Rig>(std::move(*parsed));
  return std::shared_ptr<const RegisteredRig>(std::move(out));
}

std::shared_ptr<const RegisteredRig> RigCache::Lookup(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = slots_.find(id);
  if (it == slots_.end()) return nullptr;
  lru_.splice(lru_.begin(), lru_, it->second.lru);
  return it->second.rig;
}

void RigCache::Insert(const std::shared_ptr<const RegisteredRig>& rig, std::uint64_t epoch) {
  const std::size_t bytes = EstimateBytes(*rig->rig);
  std::lock_guard<std::mutex> lock(mu_);
  if (epoch != epoch_) return;  // a delete ran meanwhile: do not resurrect anything
  if (bytes > options_.max_bytes || options_.max_entries == 0) return;  // served, not kept
  if (auto it = slots_.find(rig->id); it != slots_.end()) {
    lru_.splice(lru_.begin(), lru_, it->second.lru);
    return;  // a concurrent miss got here first; both hold the same content
  }
  while (!lru_.empty() &&
         (slots_.size() + 1 > options_.max_entries || bytes_ + bytes > options_.max_bytes)) {
    auto victim = slots_.find(lru_.back());
    bytes_ -= victim->second.bytes;
    slots_.erase(victim);
    lru_.pop_back();
  }
  lru_.push_front(rig->id);
  slots_.emplace(rig->id, Slot{rig, bytes, lru_.begin()});
  bytes_ += bytes;
  cached_->store(slots_.size());
}

Result<std::shared_ptr<const RegisteredRig>> RigCache::Get(const std::string& id) {
  if (auto hit = Lookup(id)) return hit;
  std::uint64_t epoch = 0;
  {
    std::lock_guard<std::mutex> lock(mu_);
    epoch = epoch_;
  }
  Result<storage::Rig> record = store_.GetRig(id);
  if (!record) return Unexpected(record.error());
  auto built = Build(*record);
  if (!built) {
    if (built.error().code() == StatusCode::kDataLoss) return Unexpected(built.error());
    return Unexpected(Status::DataLoss(
        fmt::format("stored rig '{}' is unusable: {}", id, built.error().ToString())));
  }
  Insert(*built, epoch);
  return *built;
}

Result<RigCache::Registered> RigCache::Register(const Rig& rig, std::string_view format) {
  if (Status s = ValidateRig(rig); !s.ok()) return Unexpected(s);
  std::string text = WriteCompactRig(rig);
  const std::string id = RigId(format, text);

  // Identical content registered before: answer it unchanged (created_at kept).
  if (auto existing = Get(id))
    return Registered{*existing, false};
  else if (existing.error().code() != StatusCode::kNotFound)
    return Unexpected(existing.error());

  // Check what will be stored parses back into a usable rig before storing it.
  storage::Rig record{id, rig.name, std::string(format), std::move(text), ""};
  if (auto probe = Build(record); !probe) {
    if (probe.error().code() == StatusCode::kInvalidArgument) return Unexpected(probe.error());
    return Unexpected(Status::Internal(probe.error().ToString()));
  }
  Result<bool> created = store_.PutRig(std::move(record));
  if (!created) return Unexpected(created.error());
  // Serve what the store holds (with its created_at), exactly as a later reload will.
  auto stored = Get(id);
  if (!stored) return Unexpected(stored.error());
  return Registered{*stored, *created};
}

Result<std::vector<std::shared_ptr<const RegisteredRig>>> RigCache::List() {
  auto infos = store_.ListRigs();
  if (!infos) return Unexpected(infos.error());
  std::vector<std::shared_ptr<const RegisteredRig>> out;
  out.reserve(infos->size());
  for (const storage::RigInfo& info : *infos) {
    auto rig = Get(info.id);
    if (!rig) {
      if (rig.error().code() == StatusCode::kNotFound) continue;  // deleted meanwhile
      return Unexpected(rig.error());
    }
    out.push_back(std::move(*rig));
  }
  return out;
}

Status RigCache::Delete(const std::string& id) {
  Status s = store_.DeleteRig(id);
  std::lock_guard<std::mutex> lock(mu_);
  ++epoch_;
  if (auto it = slots_.find(id); it != slots_.end()) {
    bytes_ -= it->second.bytes;
    lru_.erase(it->second.lru);
    slots_.erase(it);
    cached_->store(slots_.size());
  }
  return s;
}

std::size_t RigCache::size() const {
  std::lock_guard<std::mutex> lock(mu_);
  return slots_.size();
}

}  // namespace smiled::server
