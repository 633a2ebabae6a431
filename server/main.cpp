// smiled — command-line entry point. Parses flags (CLI11, each with a SMILED_*
// environment override) into the plain config structs of server/app.h and hands over.
#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "server/app.h"
#include "server/config.h"

namespace {

using smiled::server::ServeConfig;

void AddServeFlags(CLI::App& cmd, ServeConfig& c) {
  cmd.add_option("--bind", c.bind, "Address to listen on (non-loopback needs tokens)")
      ->envname("SMILED_BIND")
      ->capture_default_str();
  cmd.add_option("--port", c.port, "TCP port (0: any free port)")
      ->envname("SMILED_PORT")
      ->capture_default_str();
  cmd.add_option("--db", c.db_path, "SQLite database file")
      ->envname("SMILED_DB")
      ->capture_default_str();
  cmd.add_flag("--demo", c.demo, "Seed an empty database with the simulated demo survey")
      ->envname("SMILED_DEMO");
  cmd.add_flag("--seed-sweep", c.seed_sweep,
               "Add the built-in 4x4x4 stimulus sweep faces the database lacks (no responses)")
      ->envname("SMILED_SEED_SWEEP");
  cmd.add_option("--demo-seed", c.demo_seed, "Seed of the simulated demo survey")
      ->envname("SMILED_DEMO_SEED")
      ->capture_default_str();
  cmd.add_option("--replica-of", c.replica_of,
                 "Run as a stateless replica of this primary (http://host:port): no database")
      ->envname("SMILED_REPLICA_OF");
  cmd.add_option("--replica-poll", c.replica_poll_s,
                 "Replica: seconds between checks of the primary's model version")
      ->envname("SMILED_REPLICA_POLL")
      ->capture_default_str();
  cmd.add_option("--replica-token", c.replica_token,
                 "Replica: bearer token for the primary (env SMILED_REPLICA_TOKEN preferred)")
      ->envname("SMILED_REPLICA_TOKEN");
  cmd.add_option("--synchronous", c.synchronous,
                 "SQLite synchronous: FULL survives power loss, NORMAL only process crashes, "
                 "EXTRA is FULL plus directory syncs")
      ->envname("SMILED_SYNCHRONOUS")
      ->capture_default_str();
  cmd.add_option("--threads", c.threads, "HTTP worker threads")
      ->envname("SMILED_THREADS")
      ->capture_default_str();
  cmd.add_option("--max-queued", c.max_queued,
                 "Connections waiting for a worker before 503 + Retry-After")
      ->envname("SMILED_MAX_QUEUED")
      ->capture_default_str();
  cmd.add_option("--keep-alive-max", c.keep_alive_max_count, "Requests per keep-alive connection")
      ->envname("SMILED_KEEP_ALIVE_MAX")
      ->capture_default_str();
  cmd.add_option("--keep-alive-timeout", c.keep_alive_timeout_s, "Keep-alive idle timeout (s)")
      ->envname("SMILED_KEEP_ALIVE_TIMEOUT")
      ->capture_default_str();
  cmd.add_option("--read-timeout", c.read_timeout_s, "Socket read timeout (s)")
      ->envname("SMILED_READ_TIMEOUT")
      ->capture_default_str();
  cmd.add_option("--write-timeout", c.write_timeout_s, "Socket write timeout (s)")
      ->envname("SMILED_WRITE_TIMEOUT")
      ->capture_default_str();
  cmd.add_option("--max-body-bytes", c.max_body_bytes, "Largest request body of any route")
      ->envname("SMILED_MAX_BODY_BYTES")
      ->capture_default_str();
  cmd.add_option("--token", c.tokens, "Bearer token as role:token (admin, ingest, client)")
      ->envname("SMILED_TOKENS")
      ->delimiter(',');
  cmd.add_option("--tokens-file", c.tokens_file, "File of role:token lines")
      ->envname("SMILED_TOKENS_FILE");
  cmd.add_option("--quality-min", c.quality_min, "Lowest smile-quality rating")
      ->envname("SMILED_QUALITY_MIN")
      ->capture_default_str();
  cmd.add_option("--quality-max", c.quality_max, "Highest smile-quality rating")
      ->envname("SMILED_QUALITY_MAX")
      ->capture_default_str();
  cmd.add_option("--intents", c.intents, "Emotional intents a response may name")
      ->envname("SMILED_INTENTS")
      ->delimiter(',')
      ->capture_default_str();
  cmd.add_option("--max-batch", c.max_batch, "Responses per POST /v1/responses")
      ->envname("SMILED_MAX_BATCH")
      ->capture_default_str();
  cmd.add_option("--min-responses", c.min_responses, "Responses before a face is used")
      ->envname("SMILED_MIN_RESPONSES")
      ->capture_default_str();
  cmd.add_option("--se-fence", c.se_fence,
                 "Exclude faces whose se is above Q3 + this x IQR, or 'off'")
      ->envname("SMILED_SE_FENCE")
      ->capture_default_str();
  cmd.add_option("--bin-labels", c.bin_labels,
                 "Bin labels for a k, K=low,...,high (repeatable; env: ';' between entries)")
      ->envname("SMILED_BIN_LABELS")
      ->delimiter(';');
  cmd.add_option("--alpha", c.alpha, "Significance level of ANOVA and post-hoc tests")
      ->envname("SMILED_ALPHA")
      ->capture_default_str();
  cmd.add_option("--k-max", c.k_max, "Most bins")->envname("SMILED_K_MAX")->capture_default_str();
  cmd.add_option("--pvl-m", c.pvl_m, "PVL: positives kept per bin")
      ->envname("SMILED_PVL_M")
      ->capture_default_str();
  cmd.add_option("--pvl-n", c.pvl_n, "PVL: witnesses needed")
      ->envname("SMILED_PVL_N")
      ->capture_default_str();
  cmd.add_option("--pvl-t", c.pvl_t, "PVL: vote threshold")
      ->envname("SMILED_PVL_T")
      ->capture_default_str();
  cmd.add_option("--pvl-r", c.pvl_r, "PVL: radius in scaled space, or auto")
      ->envname("SMILED_PVL_R")
      ->capture_default_str();
  cmd.add_option("--scaling", c.scaling, "Facial-space scaling: minmax, zscore, none")
      ->envname("SMILED_SCALING")
      ->capture_default_str();
  cmd.add_option("--retrain-quiet", c.retrain_quiet_s,
                 "Retrain this long after the last ingest (s)")
      ->envname("SMILED_RETRAIN_QUIET")
      ->capture_default_str();
  cmd.add_option("--retrain-max-staleness", c.retrain_max_staleness_s,
                 "Retrain at the latest this long after the first pending ingest (s)")
      ->envname("SMILED_RETRAIN_MAX_STALENESS")
      ->capture_default_str();
  cmd.add_option("--log-format", c.log_format, "Log format: text or json")
      ->envname("SMILED_LOG_FORMAT")
      ->capture_default_str();
  cmd.add_option("--log-level", c.log_level, "Log level: trace, debug, info, warn, error")
      ->envname("SMILED_LOG_LEVEL")
      ->capture_default_str();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"smiled: varied facial expressions with a targeted level of happiness"};
  app.require_subcommand(1);

  ServeConfig serve_config;
  auto* serve = app.add_subcommand("serve", "Run the HTTP service");
  AddServeFlags(*serve, serve_config);

  std::string migrate_db = "smiled.db";
  auto* migrate = app.add_subcommand("migrate", "Apply database migrations and exit");
  migrate->add_option("--db", migrate_db, "SQLite database file")
      ->envname("SMILED_DB")
      ->capture_default_str();

  smiled::server::SimulateConfig sim_config;
  auto* simulate =
      app.add_subcommand("simulate", "Print the simulated demo survey as JSON (faces + responses)");
  simulate->add_option("--seed", sim_config.seed, "Random seed")->capture_default_str();
  simulate->add_option("--participants", sim_config.participants, "Simulated participants")
      ->capture_default_str();
  simulate->add_option("--responses", sim_config.responses, "Simulated responses")
      ->capture_default_str();

  auto* routes = app.add_subcommand("routes", "Print the routes the server registers");
  auto* version = app.add_subcommand("version", "Print the version");

  CLI11_PARSE(app, argc, argv);

  if (*serve) return smiled::server::RunServe(serve_config);
  if (*migrate) return smiled::server::RunMigrate(migrate_db);
  if (*simulate) return smiled::server::RunSimulate(sim_config);
  if (*routes) return smiled::server::RunPrintRoutes();
  if (*version) std::printf("smiled %s\n", SMILED_VERSION);
  return 0;
}
