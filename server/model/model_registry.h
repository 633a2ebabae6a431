// server/model/model_registry.h — which model versions this process serves (DESIGN §7,
// §10): the current model, swapped atomically on publish, and a small cache of other
// versions for `model_version` pinning, loaded on demand through a VersionLoader (the
// store on a primary, the primary's snapshots on a replica).
//
// The trainer (primary) and the replica feed publish into it; the routes only read it.
// A published model is never removed: a failed training or sync leaves it serving.
//
// Thread-safety: every method may be called from any thread. Current() is a lock-free
// atomic load; readers keep the model they loaded alive through their shared_ptr.
#ifndef SMILED_SERVER_MODEL_MODEL_REGISTRY_H_
#define SMILED_SERVER_MODEL_MODEL_REGISTRY_H_

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "server/model/model.h"
#include "smiled/status.h"

namespace smiled::server {

class Gauge;
class Metrics;

struct ModelRegistryOptions {
  // Versions other than the current one kept loaded for `model_version` pinning.
  std::size_t pinned_cache = 8;
};

class ModelRegistry {
 public:
  // The document text of a persisted version. Errors: NotFound for an unknown version;
  // Unavailable (or another code) when it cannot be read now.
  using VersionLoader = std::function<Result<std::string>(std::int64_t version)>;

  // `loader` may be empty (then only published versions are found); `metrics` may be null.
  ModelRegistry(ModelRegistryOptions options, VersionLoader loader,
                std::shared_ptr<Metrics> metrics);
  ModelRegistry(const ModelRegistry&) = delete;
  ModelRegistry& operator=(const ModelRegistry&) = delete;

  // Serves `model` from now on (and keeps it pinned). Null, or the version already
  // served, is ignored. Returns whether it became current.
  bool Publish(std::shared_ptr<const Model> model);

  // Drops every version held (current and pinned) and serves `model` alone from now on,
  // even under a version number already held: a replica whose primary's database changed
  // (replica.h). A load by Version() that started before is not kept. Null is ignored.
  void ReplaceAll(std::shared_ptr<const Model> model);

  // The served model, or null before the first publish.
  std::shared_ptr<const Model> Current() const;
  // 0 before the first publish.
  std::int64_t CurrentVersion() const;
  // created_at of the last published model; "" before the first.
  std::string last_published_at() const;

  // A version: the current one, a pinned one, or loaded, rebuilt and pinned.
  // Errors: NotFound for an unknown version (or no loader); DataLoss if it does not rebuild;
  // the loader's other errors; Unavailable when `cancelled` (Model::Create's) stopped the
  // rebuild.
  Result<std::shared_ptr<const Model>> Version(std::int64_t version,
                                               const std::function<bool()>& cancelled = nullptr);

 private:
  void TrimLocked(std::int64_t keep);

  const ModelRegistryOptions options_;
  const VersionLoader loader_;
  std::shared_ptr<Metrics> metrics_;
  Gauge* version_gauge_ = nullptr;

  std::atomic<std::shared_ptr<const Model>> current_;
  mutable std::mutex mu_;
  std::map<std::int64_t, std::shared_ptr<const Model>> pinned_;  // GUARDED_BY(mu_)
  std::string last_published_at_;                                // GUARDED_BY(mu_)
  std::uint64_t generation_ = 0;  // GUARDED_BY(mu_): bumped by ReplaceAll()
};

}  // namespace smiled::server

#endif  // SMILED_SERVER_MODEL_MODEL_REGISTRY_H_
