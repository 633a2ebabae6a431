#include "server/api/replication.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "server/api/api.h"
#include "server/model/model_json.h"
#include "server/rigs/rig_cache.h"

namespace smiled::server {

std::string SnapshotEtag(std::int64_t version, const std::string& fingerprint,
                         const std::string& lineage) {
  return fmt::format("\"v{}-{}-{}\"", version, StableHash(fingerprint), lineage);
}

std::string WithReplication(std::string body, const ApiContext& context) {
  if (context.store == nullptr) return body;
  const nlohmann::json replication = {
      {"lineage", context.store->lineage()},
      {"rig_set", context.rigs != nullptr ? nlohmann::json(context.rigs->set_version())
                                          : nlohmann::json(nullptr)}};
  while (!body.empty() && body.back() != '}') body.pop_back();
  if (body.empty()) return body;
  body.pop_back();
  body += ",\"replication\":";
  body += replication.dump();
  body += '}';
  return body;
}

}  // namespace smiled::server
