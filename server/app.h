// server/app.h — the subcommands of the smiled executable. main.cpp parses flags into
// these plain structs; each function returns the process exit code and logs its errors.
#ifndef SMILED_SERVER_APP_H_
#define SMILED_SERVER_APP_H_

#include <cstddef>
#include <cstdint>
#include <string>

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
};
// `smiled simulate`: prints the simulated demo survey as JSON to stdout (or, with
// --fidelity, the fidelity table of a model trained on it).
int RunSimulate(const SimulateConfig& config);

// `smiled routes`: prints every route the server registers, one "METHOD /path" a line.
int RunPrintRoutes();

}  // namespace smiled::server

#endif  // SMILED_SERVER_APP_H_
