#include "server/rigs/rig_cache.h"

#include <algorithm>
#include <array>
#include <random>
#include <utility>

#include <fmt/format.h>
#include <openssl/evp.h>

#include "server/metrics/metrics.h"
#include "server/model/model_json.h"
#include "server/rigs/solver_pool.h"
#include "smiled/rig_io.h"

namespace smiled::server {
namespace {

Status NoStore() {
  return Status::FailedPrecondition("a replica's rig cache has no store: the primary owns rigs");
}

// 16 random hex digits: distinguishes one process's rig-set versions from another's.
std::string RandomBootId() {
  std::random_device device;
  const std::uint64_t hi = device();
  const std::uint64_t lo = device();
  return fmt::format("{:016x}", (hi << 32) ^ lo);
}

}  // namespace

RigCache::RigCache(storage::Store& store, std::shared_ptr<Metrics> metrics, RigCacheOptions options)
    : RigCache(&store, RigFetcher(), std::move(metrics), options) {}

RigCache::RigCache(RigFetcher fetch, std::shared_ptr<Metrics> metrics, RigCacheOptions options)
    : RigCache(nullptr, std::move(fetch), std::move(metrics), options) {}

RigCache::RigCache(storage::Store* store, RigFetcher fetch, std::shared_ptr<Metrics> metrics,
                   RigCacheOptions options)
    : store_(store),
      fetch_(std::move(fetch)),
      options_(options),
      boot_id_(RandomBootId()),
      metrics_(std::move(metrics)),
      mu_(std::make_shared<std::mutex>()),
      cached_(std::make_shared<std::atomic<std::size_t>>(0)) {
  if (!metrics_) return;
  metrics_->SetGaugeCallback("smiled_rigs_cached", "Rigs parsed and held in the rig cache", {},
                             [cached = cached_] { return static_cast<double>(cached->load()); });
  if (fetch_) {
    fetches_ = &metrics_->GetCounter("smiled_replica_rig_fetches_total",
                                     "Rigs a replica fetched from its primary on a cache miss");
    refused_ = &metrics_->GetCounter(
        "smiled_replica_rig_fetches_refused_total",
        "Rigs fetched from the primary whose content did not hash to the id asked for");
  }
}

RigCache::~RigCache() {
  SmileSolverPool::Dropped dropped;  // destroyed after the lock is released
  std::lock_guard<std::mutex> lock(*mu_);
  for (auto& [id, slot] : slots_) slot.rig->solvers->DetachLocked(&dropped);
}

std::size_t RigCache::RigBytes(const Rig& rig) {
  const std::size_t columns = rig.blendshapes.size() + rig.correctives.size() + 1;
  std::size_t names = 0;
  for (const Blendshape& b : rig.blendshapes) names += b.name.size() + b.source_name.size();
  for (const std::string& p : rig.points) names += p.size();
  return rig.points.size() * columns * 3 * sizeof(double) + names + 256;
}

namespace {

// What the id hashes: the format name, a newline, the compact JSON.
std::string IdInput(std::string_view format, std::string_view compact_json) {
  std::string text;
  text.reserve(format.size() + 1 + compact_json.size());
  text.append(format).append("\n").append(compact_json);
  return text;
}

}  // namespace

Result<std::string> Sha256Hex(std::string_view bytes) {
  std::array<unsigned char, EVP_MAX_MD_SIZE> digest{};
  unsigned int length = 0;
  // EVP_Digest of in-memory input fails only when libcrypto cannot allocate.
  if (EVP_Digest(bytes.data(), bytes.size(), digest.data(), &length, EVP_sha256(), nullptr) != 1 ||
      length != 32) {
    return Unexpected(Status::Internal("libcrypto could not compute a SHA-256"));
  }
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out(2 * length, '0');
  for (unsigned int i = 0; i < length; ++i) {
    out[2 * i] = kHex[digest[i] >> 4];
    out[2 * i + 1] = kHex[digest[i] & 0xf];
  }
  return out;
}

Result<std::string> RigCache::RigId(std::string_view format, std::string_view compact_json) {
  Result<std::string> hex = Sha256Hex(IdInput(format, compact_json));
  if (!hex) return Unexpected(hex.error());
  return "rig_" + hex->substr(0, kRigIdHexDigits);
}

std::string RigCache::LegacyRigId(std::string_view format, std::string_view compact_json) {
  return "rig_" + StableHash(IdInput(format, compact_json));
}

Status RigCache::CheckContentId(const storage::Rig& record) {
  std::string expected;
  if (record.id.size() == 4 + kRigIdHexDigits) {
    Result<std::string> id = RigId(record.format, record.data);
    if (!id) return id.error();
    expected = std::move(*id);
  } else {
    expected = LegacyRigId(record.format, record.data);
  }
  if (expected == record.id) return Status::Ok();
  return Status::DataLoss(fmt::format("the content received for rig '{}' hashes to '{}': refused",
                                      record.id, expected));
}

Result<std::shared_ptr<const RegisteredRig>> RigCache::Build(const storage::Rig& record) const {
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
  out->solvers = std::make_shared<SmileSolverPool>(mu_);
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
  std::lock_guard<std::mutex> lock(*mu_);
  auto it = slots_.find(id);
  if (it == slots_.end()) return nullptr;
  lru_.splice(lru_.begin(), lru_, it->second.lru);
  return it->second.rig;
}

void RigCache::Insert(const std::shared_ptr<const RegisteredRig>& rig, std::uint64_t epoch) {
  const std::size_t bytes = RigBytes(*rig->rig);
  SmileSolverPool::Dropped dropped;  // destroyed after the lock is released
  std::vector<std::shared_ptr<const RegisteredRig>> evicted;  // likewise
  std::lock_guard<std::mutex> lock(*mu_);
  if (epoch != epoch_) return;  // a delete ran meanwhile: do not resurrect anything
  if (bytes > options_.max_bytes || options_.max_entries == 0) return;  // served, not kept
  if (auto it = slots_.find(rig->id); it != slots_.end()) {
    lru_.splice(lru_.begin(), lru_, it->second.lru);
    return;  // a concurrent miss got here first; both hold the same content
  }
  TrimIdleLocked(bytes, &dropped);  // idle solvers go before any rig
  while (!lru_.empty() &&
         (slots_.size() + 1 > options_.max_entries || bytes_ + bytes > options_.max_bytes)) {
    auto victim = slots_.find(lru_.back());
    evicted.push_back(victim->second.rig);
    RemoveLocked(victim, &dropped);
  }
  rig->solvers->AttachLocked(this);
  lru_.push_front(rig->id);
  slots_.emplace(rig->id, Slot{rig, bytes, lru_.begin()});
  bytes_ += bytes;
  cached_->store(slots_.size());
}

void RigCache::RemoveLocked(Slots::iterator slot, SmileSolverPool::Dropped* dropped) {
  slot->second.rig->solvers->DetachLocked(dropped);  // refunds its idle solvers
  bytes_ -= slot->second.bytes;
  lru_.erase(slot->second.lru);
  slots_.erase(slot);
}

void RigCache::TrimIdleLocked(std::size_t more, SmileSolverPool::Dropped* dropped) {
  for (auto id = lru_.rbegin();
       id != lru_.rend() && solver_bytes_ > 0 && bytes_ + more > options_.max_bytes; ++id) {
    SmileSolverPool& pool = *slots_.at(*id).rig->solvers;
    while (bytes_ + more > options_.max_bytes && pool.DropOldestIdleLocked(dropped)) {
    }
  }
}

bool RigCache::ChargeLocked(std::size_t bytes, SmileSolverPool::Dropped* dropped) {
  TrimIdleLocked(bytes, dropped);
  if (bytes_ + bytes > options_.max_bytes) return false;  // rigs come first
  bytes_ += bytes;
  solver_bytes_ += bytes;
  return true;
}

void RigCache::RefundLocked(std::size_t bytes) {
  bytes_ -= bytes;
  solver_bytes_ -= bytes;
}

namespace {
// "rig_" + 60 hex digits (SHA-256 ids) or 16 (legacy FNV-1a ids): the only ids a rig can
// have. A replica answers any other id as the primary would (404) without asking it, so
// made-up ids cannot keep its workers waiting on the primary (found by probing).
bool IsWellFormedRigId(std::string_view id) {
  constexpr std::string_view kPrefix = "rig_";
  if (!id.starts_with(kPrefix)) return false;
  const std::string_view hex = id.substr(kPrefix.size());
  if (hex.size() != RigCache::kRigIdHexDigits && hex.size() != 16) return false;
  return std::all_of(hex.begin(), hex.end(),
                     [](char c) { return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'); });
}
}  // namespace

Result<std::shared_ptr<const RegisteredRig>> RigCache::Get(const std::string& id) {
  if (auto hit = Lookup(id)) return hit;
  if (store_ == nullptr && !IsWellFormedRigId(id)) {
    return Unexpected(Status::NotFound(fmt::format("no rig '{}'", id), "id"));
  }
  std::promise<Loaded> promise;
  std::unique_lock<std::mutex> lock(*mu_);
  if (auto it = slots_.find(id); it != slots_.end()) return it->second.rig;
  if (auto flight = flights_.find(id); flight != flights_.end()) {
    const std::shared_future<Loaded> pending = flight->second;
    lock.unlock();  // a load of this id is under way: wait for its result
    return pending.get();
  }
  flights_.emplace(id, promise.get_future().share());
  const std::uint64_t epoch = epoch_;
  lock.unlock();
  Loaded result = Load(id, epoch);
  lock.lock();
  flights_.erase(id);
  lock.unlock();
  promise.set_value(result);
  return result;
}

RigCache::Loaded RigCache::Load(const std::string& id, std::uint64_t epoch) {
  Result<storage::Rig> record = store_ != nullptr ? store_->GetRig(id) : fetch_(id);
  if (!record) return Unexpected(record.error());
  if (store_ == nullptr) {
    if (fetches_) fetches_->Inc();
    Status checked = record->id == id
                         ? CheckContentId(*record)
                         : Status::DataLoss(fmt::format(
                               "asked for rig '{}', received '{}': refused", id, record->id));
    if (!checked.ok()) {
      if (refused_) refused_->Inc();
      return Unexpected(checked);
    }
  }
  auto built = Build(*record);
  if (!built) {
    if (built.error().code() == StatusCode::kDataLoss) return Unexpected(built.error());
    return Unexpected(Status::DataLoss(
        fmt::format("stored rig '{}' is unusable: {}", id, built.error().ToString())));
  }
  Insert(*built, epoch);
  return *built;
}

Result<std::optional<RigCache::Registered>> RigCache::FindExisting(std::string_view format,
                                                                   const std::string& text,
                                                                   const std::string& id) {
  if (auto existing = Get(id))
    return Registered{*existing, false};
  else if (existing.error().code() != StatusCode::kNotFound)
    return Unexpected(existing.error());
  // The same content stored by an earlier release under its 64-bit FNV id: the same rig
  // (the stored text is compared, so an FNV collision is never taken for it).
  auto legacy = Get(LegacyRigId(format, text));
  if (!legacy) {
    if (legacy.error().code() == StatusCode::kNotFound) return std::optional<Registered>();
    return Unexpected(legacy.error());
  }
  if ((*legacy)->format == format && WriteCompactRig(*(*legacy)->rig) == text) {
    return Registered{*legacy, false};
  }
  return std::optional<Registered>();
}

Result<RigCache::Registered> RigCache::Register(const Rig& rig, std::string_view format,
                                                const storage::RigAsset* asset) {
  if (store_ == nullptr) return Unexpected(NoStore());
  if (Status s = ValidateRig(rig); !s.ok()) return Unexpected(s);
  std::string text = WriteCompactRig(rig);
  const Result<std::string> hashed = RigId(format, text);
  if (!hashed) return Unexpected(hashed.error());
  const std::string& id = *hashed;

  // Identical content registered before: answer it unchanged (created_at kept).
  auto existing = FindExisting(format, text, id);
  if (!existing) return Unexpected(existing.error());
  if (*existing) {
    if (asset == nullptr) return std::move(**existing);
    storage::RigAsset keep = *asset;
    keep.rig_id = (*existing)->rig->id;
    auto kept = store_->PutRigAsset(std::move(keep));
    if (kept) return std::move(**existing);
    // Deleted since it was found: register it anew below.
    if (kept.error().code() != StatusCode::kNotFound) return Unexpected(kept.error());
  }

  // Check what will be stored parses back into a usable rig before storing it.
  storage::Rig record{id, rig.name, std::string(format), std::move(text), ""};
  if (auto probe = Build(record); !probe) {
    if (probe.error().code() == StatusCode::kInvalidArgument) return Unexpected(probe.error());
    return Unexpected(Status::Internal(probe.error().ToString()));
  }
  std::uint64_t epoch = 0;
  {
    std::lock_guard<std::mutex> lock(*mu_);
    epoch = epoch_;
  }
  // Insert-or-find and read back in one store transaction: a DELETE racing this upload
  // runs wholly before (the rig is created again) or after (it is found), never between.
  std::optional<storage::RigAsset> with;
  if (asset != nullptr) {
    with = *asset;
    with->rig_id = id;
  }
  auto stored = store_->FindOrPutRig(std::move(record), with ? &*with : nullptr);
  if (!stored) return Unexpected(stored.error());
  // Serve what the store holds (with its created_at), exactly as a later reload will.
  auto built = Build(stored->rig);
  if (!built) return Unexpected(Status::Internal(built.error().ToString()));
  Insert(*built, epoch);
  return Registered{*built, stored->created};
}

Result<std::vector<std::shared_ptr<const RegisteredRig>>> RigCache::List() {
  if (store_ == nullptr) return Unexpected(NoStore());
  auto infos = store_->ListRigs();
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

void RigCache::Evict(const std::string& id) {
  SmileSolverPool::Dropped dropped;              // destroyed after the lock is released
  std::shared_ptr<const RegisteredRig> evicted;  // likewise
  std::lock_guard<std::mutex> lock(*mu_);
  ++epoch_;  // loads under way do not insert what they read
  if (auto it = slots_.find(id); it != slots_.end()) {
    evicted = it->second.rig;
    RemoveLocked(it, &dropped);
    cached_->store(slots_.size());
  }
}

Status RigCache::Delete(const std::string& id) {
  if (store_ == nullptr) return NoStore();
  // Out of the cache before the store delete commits, so no call served from the cache
  // outlives the rig's row (the store delete can take a group commit); and again after,
  // for a load that read the row before the delete and inserted it meanwhile.
  Evict(id);
  Status s = store_->DeleteRig(id);
  if (s.ok()) deletes_.fetch_add(1);
  Evict(id);
  return s;
}

void RigCache::Clear() {
  SmileSolverPool::Dropped dropped;  // destroyed after the lock is released
  std::vector<std::shared_ptr<const RegisteredRig>> evicted;  // likewise
  std::lock_guard<std::mutex> lock(*mu_);
  ++epoch_;
  while (!slots_.empty()) {
    evicted.push_back(slots_.begin()->second.rig);
    RemoveLocked(slots_.begin(), &dropped);
  }
  cached_->store(0);  // bytes_ is back to 0 when every charge was refunded
}

std::string RigCache::set_version() const {
  return fmt::format("{}-{}", boot_id_, deletes_.load());
}

std::size_t RigCache::bytes() const {
  std::lock_guard<std::mutex> lock(*mu_);
  return bytes_;
}

std::size_t RigCache::solver_bytes() const {
  std::lock_guard<std::mutex> lock(*mu_);
  return solver_bytes_;
}

std::size_t RigCache::size() const {
  std::lock_guard<std::mutex> lock(*mu_);
  return slots_.size();
}

}  // namespace smiled::server
