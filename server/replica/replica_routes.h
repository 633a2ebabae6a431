// server/replica/replica_routes.h — what a replica answers itself (DESIGN §10), registered
// before the shared route groups so that these win (HttpServer tries routes in order):
//  - GET /readyz: ready once a snapshot arrived; "replica" says whether the primary is
//    reachable (a stale replica stays ready: it keeps serving its last good model);
//  - GET /v1/model/versions/{v}: the snapshot from memory (or fetched from the primary),
//    with the primary's ETag, so caches and other replicas see one resource;
//  - every route of the primary that needs its database (ingest, faces, survey, the rig
//    list and rig writes, retrain, the version list) answers 421 Misdirected Request, type
//    urn:smiled:problem:replica-read-only, naming the primary. The generation routes
//    (GET /v1/smiles, POST /v1/solve, GET /v1/model, /v1/model/tradeoff) and the rig reads
//    (GET /v1/rigs/{id}, /v1/rigs/{id}/smiles, POST /v1/rigs/{id}/solve: DESIGN §14) stay
//    with the shared handlers, which read the model registry and the replica's rig cache
//    (rigs fetched from the primary on a miss) only.
#ifndef SMILED_SERVER_REPLICA_REPLICA_ROUTES_H_
#define SMILED_SERVER_REPLICA_REPLICA_ROUTES_H_

#include <cstddef>
#include <string>
#include <vector>

#include "server/http/http_server.h"
#include "server/model/model_registry.h"
#include "server/replica/replica.h"

namespace smiled::server {

// Whether a route of the primary (method + OpenAPI path template) is served by a replica
// from its model snapshot alone.
bool ServedByReplica(const std::string& method, const std::string& path_template);

// Pointers are non-owning and outlive the server.
struct ReplicaRoutesContext {
  Replica* replica = nullptr;
  ModelRegistry* models = nullptr;
  std::size_t max_body_bytes = 0;  // body cap of refused body routes (so they answer 421)
};

// Registers /readyz, /v1/model/versions/{v} and a 421 refusal for each route in
// `primary_routes` that ServedByReplica rejects (with that route's role).
void RegisterReplicaRoutes(HttpServer& server, const ReplicaRoutesContext& context,
                           const std::vector<RouteInfo>& primary_routes);

}  // namespace smiled::server

#endif  // SMILED_SERVER_REPLICA_REPLICA_ROUTES_H_
