// server/api/api.h — the routes of API v1 (DESIGN §6), grouped by who calls them. Each
// Register* function adds its routes to the server; handlers parse the request, call the
// store / model registry / trainer / rig cache, and serialise the answer (proto/openapi.json is the
// contract). They never throw and answer problem+json for every error.
#ifndef SMILED_SERVER_API_API_H_
#define SMILED_SERVER_API_API_H_

#include <memory>

#include "server/api/api_util.h"
#include "server/config.h"
#include "server/http/http_server.h"
#include "server/metrics/metrics.h"
#include "server/model/model_registry.h"
#include "server/storage/store.h"
#include "server/trainer/trainer.h"

namespace smiled::server {

class RigCache;

// What handlers share. Pointers are non-owning and outlive the server.
struct ApiContext {
  const ServeConfig* config = nullptr;
  storage::Store* store = nullptr;
  ModelRegistry* models = nullptr;  // the served model versions (every model read)
  Trainer* trainer = nullptr;       // retrain, ingest notices, face states; null on a replica
  RigCache* rigs = nullptr;
  std::shared_ptr<Metrics> metrics;
  // The seed of a request that gives none (app.cpp: RandomSeedSource()). Empty: such
  // requests get a 500 naming the missing wiring.
  SeedSource seeds;
};

// GET /healthz, /readyz, /metrics, /v1/openapi.json.
void RegisterOpsRoutes(HttpServer& server, const ApiContext& context);
// Faces, survey, responses (the tablet app and admins).
void RegisterIngestRoutes(HttpServer& server, const ApiContext& context);
// GET /v1/model*, POST /v1/model/retrain, GET /v1/smiles.
void RegisterModelRoutes(HttpServer& server, const ApiContext& context);
// GET/POST /v1/predict: the perception model at facial-space points (DESIGN §11).
void RegisterPredictRoutes(HttpServer& server, const ApiContext& context);
// GET /v1/model/calibration: the perception model's leave-one-out diagnostics per face.
void RegisterCalibrationRoutes(HttpServer& server, const ApiContext& context);
// Rigs, solves and rig smiles.
void RegisterRigRoutes(HttpServer& server, const ApiContext& context);
// Every route of the service (the above plus the web pages), as `smiled serve` has them.
void RegisterAllRoutes(HttpServer& server, const ApiContext& context);

}  // namespace smiled::server

#endif  // SMILED_SERVER_API_API_H_
