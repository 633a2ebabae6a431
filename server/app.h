// server/app.h — the subcommands of the smiled executable. main.cpp parses flags into
// these plain structs; each function returns the process exit code and logs its errors.
#ifndef SMILED_SERVER_APP_H_
#define SMILED_SERVER_APP_H_

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "server/config.h"

namespace smiled::server {

// `smiled serve`: opens (and migrates) the database, optionally seeds the demo survey,
// restores the last published model, starts the trainer and the HTTP server, and runs
// until SIGTERM/SIGINT (graceful: in-flight requests finish, the writer flushes).
int RunServe(const ServeConfig& config);

// `smiled migrate`: applies pending migrations to `db_path` and exits.
int RunMigrate(const std::string& db_path);

struct SimulateConfig {
  std::uint64_t seed = 17002;
  int participants = 900;
  int responses = 10000;
  // --fidelity: instead of the survey, train on it and print how often generated smiles
  // are truly at their level (server/simulate/fidelity.h), at this c, with these samples.
  bool fidelity = false;
  double min_confidence = 0.9;
  std::size_t samples = 2000;
  // --policy sweep|adaptive: instead of the survey, run the whole survey loop in-process
  // (server/simulate/survey_loop.h) for `responses` and print the fidelity at checkpoints.
  std::string policy;
  std::int64_t retrain_every = 500;
  std::vector<std::int64_t> checkpoints;  // empty: every 1000 and the end
  double sweep_share = 0.2;
  int adaptive_max_faces = 64;
  int adaptive_faces_per_model = 8;
  double adaptive_min_distance = 0.08;
  std::string adaptive_rule = "misclassification";
};
// `smiled simulate`: prints the simulated demo survey as JSON to stdout (or, with
// --fidelity, the fidelity table of a model trained on it).
int RunSimulate(const SimulateConfig& config);

// `smiled routes`: prints every route the server registers, one "METHOD /path" a line.
int RunPrintRoutes();

}  // namespace smiled::server

#endif  // SMILED_SERVER_APP_H_
