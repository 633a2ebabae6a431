// smiled — command-line entry point. Parses flags (CLI11, each with a SMILED_*
// environment override) into the plain config structs of server/app.h and hands over.
#include <cstdio>
#include <cstdlib>
#include <string>

#include <CLI/CLI.hpp>

#include "server/app.h"
#include "server/config.h"

namespace {

using smiled::server::ServeConfig;

// An option with its SMILED_* environment variable and its default shown in --help.
template <class T>
CLI::Option* Opt(CLI::App& cmd, const char* flag, T& value, const char* help, const char* env) {
  return cmd.add_option(flag, value, help)->envname(env)->capture_default_str();
}

void AddNetworkFlags(CLI::App& cmd, ServeConfig& c) {
  Opt(cmd, "--bind", c.bind, "Address to listen on (non-loopback needs tokens)", "SMILED_BIND");
  Opt(cmd, "--port", c.port, "TCP port (0: any free port)", "SMILED_PORT");
  Opt(cmd, "--threads", c.threads, "HTTP worker threads", "SMILED_THREADS");
  Opt(cmd, "--max-queued", c.max_queued,
      "Connections waiting for a worker before 503 + Retry-After", "SMILED_MAX_QUEUED");
  Opt(cmd, "--keep-alive-max", c.keep_alive_max_count, "Requests per keep-alive connection",
      "SMILED_KEEP_ALIVE_MAX");
  Opt(cmd, "--keep-alive-timeout", c.keep_alive_timeout_s, "Keep-alive idle timeout (s)",
      "SMILED_KEEP_ALIVE_TIMEOUT");
  Opt(cmd, "--read-timeout", c.read_timeout_s, "Socket read timeout (s)", "SMILED_READ_TIMEOUT");
  Opt(cmd, "--write-timeout", c.write_timeout_s, "Socket write timeout (s)",
      "SMILED_WRITE_TIMEOUT");
  Opt(cmd, "--max-body-bytes", c.max_body_bytes, "Largest request body of any route",
      "SMILED_MAX_BODY_BYTES");
  cmd.add_option("--token", c.tokens, "Bearer token as role:token (admin, ingest, client)")
      ->envname("SMILED_TOKENS")
      ->delimiter(',');
  cmd.add_option("--tokens-file", c.tokens_file, "File of role:token lines")
      ->envname("SMILED_TOKENS_FILE");
}

void AddStorageFlags(CLI::App& cmd, ServeConfig& c) {
  Opt(cmd, "--db", c.db_path, "SQLite database file", "SMILED_DB");
  cmd.add_flag("--demo", c.demo, "Seed an empty database with the simulated demo survey")
      ->envname("SMILED_DEMO");
  cmd.add_flag("--seed-sweep", c.seed_sweep,
               "Add the built-in 4x4x4 stimulus sweep faces the database lacks (no responses)")
      ->envname("SMILED_SEED_SWEEP");
  Opt(cmd, "--demo-seed", c.demo_seed, "Seed of the simulated demo survey", "SMILED_DEMO_SEED");
  Opt(cmd, "--rig-cache-mb", c.rig_cache_mb,
      "MiB of parsed rigs kept in memory (least recently used go first; a replica fetches "
      "the others from its primary again)",
      "SMILED_RIG_CACHE_MB");
  Opt(cmd, "--synchronous", c.synchronous,
      "SQLite synchronous: FULL survives power loss, NORMAL only process crashes, "
      "EXTRA is FULL plus directory syncs",
      "SMILED_SYNCHRONOUS");
}

void AddReplicaFlags(CLI::App& cmd, ServeConfig& c) {
  cmd.add_option("--replica-of", c.replica_of,
                 "Run as a stateless replica of this primary (http://host:port): no database")
      ->envname("SMILED_REPLICA_OF")
      ->check([](const std::string& v) {
        return v.empty() ? std::string("must not be empty (omit it to run a primary)")
                         : std::string();
      });
  Opt(cmd, "--replica-poll", c.replica_poll_s,
      "Replica: seconds between checks of the primary's model version", "SMILED_REPLICA_POLL");
  cmd.add_option("--replica-token", c.replica_token,
                 "Replica: bearer token for the primary (env SMILED_REPLICA_TOKEN preferred)")
      ->envname("SMILED_REPLICA_TOKEN");
}

void AddSurveyFlags(CLI::App& cmd, ServeConfig& c) {
  Opt(cmd, "--quality-min", c.quality_min, "Lowest smile-quality rating", "SMILED_QUALITY_MIN");
  Opt(cmd, "--quality-max", c.quality_max, "Highest smile-quality rating", "SMILED_QUALITY_MAX");
  Opt(cmd, "--intents", c.intents, "Emotional intents a response may name", "SMILED_INTENTS")
      ->delimiter(',');
  Opt(cmd, "--max-batch", c.max_batch, "Responses per POST /v1/responses", "SMILED_MAX_BATCH");
  Opt(cmd, "--survey-policy", c.survey_policy,
      "survey/next: sweep (least-rated face) or adaptive (where a rating teaches the model "
      "most, once a model with a perception model is served)",
      "SMILED_SURVEY_POLICY");
  Opt(cmd, "--survey-sweep-share", c.survey_sweep_share,
      "Adaptive survey: share of picks kept on the sweep's least-rated faces, in [0,1]",
      "SMILED_SURVEY_SWEEP_SHARE");
  Opt(cmd, "--survey-lease", c.survey_lease_s,
      "survey/next: seconds a handed-out face stays out of the participant's other hand-outs "
      "unless rated (a face never rated comes back then)",
      "SMILED_SURVEY_LEASE");
  Opt(cmd, "--adaptive-max-faces", c.adaptive_max_faces,
      "Adaptive survey: most new stimuli the service creates", "SMILED_ADAPTIVE_MAX_FACES");
  Opt(cmd, "--adaptive-faces-per-model", c.adaptive_faces_per_model,
      "Adaptive survey: most new stimuli created while one model version is served",
      "SMILED_ADAPTIVE_FACES_PER_MODEL");
  Opt(cmd, "--adaptive-min-distance", c.adaptive_min_distance,
      "Adaptive survey: least distance of a new stimulus to any face (stimulus box = unit cube)",
      "SMILED_ADAPTIVE_MIN_DISTANCE");
  Opt(cmd, "--adaptive-rule", c.adaptive_rule,
      "Adaptive survey: acquisition rule, misclassification or straddle", "SMILED_ADAPTIVE_RULE");
  Opt(cmd, "--adaptive-candidates", c.adaptive_candidates,
      "Adaptive survey: candidate points scored per request", "SMILED_ADAPTIVE_CANDIDATES");
}

void AddTrainingFlags(CLI::App& cmd, ServeConfig& c) {
  Opt(cmd, "--min-responses", c.min_responses, "Responses before a face is used",
      "SMILED_MIN_RESPONSES");
  Opt(cmd, "--se-fence", c.se_fence, "Exclude faces whose se is above Q3 + this x IQR, or 'off'",
      "SMILED_SE_FENCE");
  cmd.add_option("--bin-labels", c.bin_labels,
                 "Bin labels for a k, K=low,...,high (repeatable; env: ';' between entries)")
      ->envname("SMILED_BIN_LABELS")
      ->delimiter(';');
  Opt(cmd, "--alpha", c.alpha, "Significance level of ANOVA and post-hoc tests", "SMILED_ALPHA");
  Opt(cmd, "--k-max", c.k_max, "Most bins", "SMILED_K_MAX");
  Opt(cmd, "--pvl-m", c.pvl_m,
      "PVL: positives kept per bin, or 'positives' (each bin keeps max(8, ceil(its positives/4)))",
      "SMILED_PVL_M");
  Opt(cmd, "--pvl-n", c.pvl_n, "PVL: witnesses needed", "SMILED_PVL_N");
  Opt(cmd, "--pvl-t", c.pvl_t, "PVL: vote threshold", "SMILED_PVL_T");
  Opt(cmd, "--pvl-r", c.pvl_r, "PVL: radius in scaled space, or auto", "SMILED_PVL_R");
  Opt(cmd, "--scaling", c.scaling, "Facial-space scaling: minmax, zscore, none", "SMILED_SCALING");
  Opt(cmd, "--retrain-quiet", c.retrain_quiet_s, "Retrain this long after the last ingest (s)",
      "SMILED_RETRAIN_QUIET");
  Opt(cmd, "--retrain-max-staleness", c.retrain_max_staleness_s,
      "Retrain at the latest this long after the first pending ingest (s)",
      "SMILED_RETRAIN_MAX_STALENESS");
  Opt(cmd, "--min-confidence", c.min_confidence,
      "Generation: default min_confidence in [0,1) (region=pvl keeps PVL points whose level "
      "confidence is at least this; 0 = the report's region)",
      "SMILED_MIN_CONFIDENCE");
  Opt(cmd, "--tradeoff-concurrency", c.tradeoff_concurrency,
      "Trade-off curves computed at once (an uncached one costs about a second of CPU at "
      "2,000 faces; beyond: requests wait for a slot, 15 s and 3 per slot at most, then 503)",
      "SMILED_TRADEOFF_CONCURRENCY");
  cmd.add_flag("--tradeoff-warm-up,!--no-tradeoff-warm-up", c.tradeoff_warm_up,
               "Each published model computes its default trade-off curves in the background "
               "(on by default)")
      ->envname("SMILED_TRADEOFF_WARM_UP");
}

void AddServeFlags(CLI::App& cmd, ServeConfig& c) {
  AddNetworkFlags(cmd, c);
  AddStorageFlags(cmd, c);
  AddReplicaFlags(cmd, c);
  AddSurveyFlags(cmd, c);
  AddTrainingFlags(cmd, c);
  Opt(cmd, "--log-format", c.log_format, "Log format: text or json", "SMILED_LOG_FORMAT");
  Opt(cmd, "--log-level", c.log_level, "Log level: trace, debug, info, warn, error",
      "SMILED_LOG_LEVEL");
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
  simulate->add_flag("--fidelity", sim_config.fidelity,
                     "Train on the survey and print the true precision of generated smiles per "
                     "level (the simulator's truth function), instead of the survey");
  simulate
      ->add_option("--min-confidence", sim_config.min_confidence,
                   "--fidelity: min_confidence of the pvl and perception settings, in [0,1)")
      ->capture_default_str();
  simulate
      ->add_option("--samples", sim_config.samples,
                   "--fidelity: points drawn per level and setting")
      ->capture_default_str();

  simulate
      ->add_option("--policy", sim_config.policy,
                   "Run the survey loop in-process under this survey policy (sweep or adaptive): "
                   "simulated raters answer what survey/next hands out, --responses in all, and "
                   "print the model's fidelity at checkpoints")
      ->check(CLI::IsMember({"sweep", "adaptive"}));
  simulate
      ->add_option("--retrain-every", sim_config.retrain_every,
                   "--policy: retrain after every this many responses")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  simulate
      ->add_option("--checkpoints", sim_config.checkpoints,
                   "--policy: response counts to measure at (default every 1000 and the end)")
      ->delimiter(',');
  simulate
      ->add_option("--survey-sweep-share", sim_config.sweep_share,
                   "--policy adaptive: share of picks kept on the sweep")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  simulate
      ->add_option("--adaptive-max-faces", sim_config.adaptive_max_faces,
                   "--policy adaptive: most new stimuli")
      ->check(CLI::Range(0, 10000))
      ->capture_default_str();
  simulate
      ->add_option("--adaptive-faces-per-model", sim_config.adaptive_faces_per_model,
                   "--policy adaptive: most new stimuli per model version")
      ->check(CLI::Range(1, 10000))
      ->capture_default_str();
  simulate
      ->add_option("--adaptive-min-distance", sim_config.adaptive_min_distance,
                   "--policy adaptive: least distance of a new stimulus to any face (box units)")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  simulate
      ->add_option("--adaptive-rule", sim_config.adaptive_rule,
                   "--policy adaptive: misclassification or straddle")
      ->check(CLI::IsMember({"misclassification", "straddle"}))
      ->capture_default_str();

  auto* routes = app.add_subcommand("routes", "Print the routes the server registers");
  auto* version = app.add_subcommand("version", "Print the version");

  CLI11_PARSE(app, argc, argv);

  // An empty SMILED_REPLICA_OF (a Deployment whose value came out empty) would otherwise
  // start a second, empty primary: refuse it like an empty --replica-of (found by probing).
  if (const char* env = std::getenv("SMILED_REPLICA_OF");
      *serve && env != nullptr && *env == '\0' && serve_config.replica_of.empty()) {
    std::fprintf(stderr,
                 "smiled: invalid configuration: SMILED_REPLICA_OF is set but empty (unset it to "
                 "run a primary)\n");
    return 2;
  }
  if (*serve) return smiled::server::RunServe(serve_config);
  if (*migrate) return smiled::server::RunMigrate(migrate_db);
  if (*simulate) return smiled::server::RunSimulate(sim_config);
  if (*routes) return smiled::server::RunPrintRoutes();
  if (*version) std::printf("smiled %s\n", SMILED_VERSION);
  return 0;
}
