// server/api/replication.h — what a primary publishes for its replicas (DESIGN §10, §14),
// beside the model version they poll:
//  - the database's lineage id (storage::Store::lineage()), in GET /v1/model's
//    "replication" member, in every snapshot (GET /v1/model/versions/{v}: the
//    X-Smiled-Lineage header) and in the snapshot's ETag, so that two databases' version
//    1 are never one resource;
//  - the rig-set version (RigCache::set_version()), which changes whenever a rig is
//    deleted: a replica that sees it change drops the rigs it holds.
//
// Thread-safety: free functions on values.
#ifndef SMILED_SERVER_API_REPLICATION_H_
#define SMILED_SERVER_API_REPLICATION_H_

#include <cstdint>
#include <string>

namespace smiled::server {

struct ApiContext;

// The header of a snapshot that names its database's lineage.
inline constexpr const char* kLineageHeader = "X-Smiled-Lineage";

// The strong ETag of snapshot `version`: version, fingerprint and lineage.
std::string SnapshotEtag(std::int64_t version, const std::string& fingerprint,
                         const std::string& lineage);

// `body` (a JSON object's text) with "replication": {"lineage", "rig_set"} appended when
// `context` has a store (a primary); unchanged otherwise (a replica's own GET /v1/model).
std::string WithReplication(std::string body, const ApiContext& context);

}  // namespace smiled::server

#endif  // SMILED_SERVER_API_REPLICATION_H_
