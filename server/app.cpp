// The subcommands of smiled: wiring only. Every piece (store, trainer, HTTP edge, routes)
// is built here and handed to the ones that need it (no globals, STYLE.md).
#include "server/app.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <system_error>
#include <vector>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "server/api/api.h"
#include "server/http/auth.h"
#include "server/http/http_server.h"
#include "server/http/logging.h"
#include "server/http/signals.h"
#include "server/metrics/metrics.h"
#include "server/model/model_registry.h"
#include "server/replica/primary_client.h"
#include "server/replica/replica.h"
#include "server/replica/replica_routes.h"
#include "server/rigs/rig_cache.h"
#include "server/simulate/fidelity.h"
#include "server/simulate/simulate.h"
#include "server/simulate/survey_loop.h"
#include "server/storage/store.h"
#include "server/trainer/trainer.h"
#include "server/web/web_routes.h"

namespace smiled::server {
namespace {

using std::chrono::duration_cast;
using Seconds = std::chrono::duration<double>;

Result<TrainerOptions> TrainerOptionsFrom(const ServeConfig& c) {
  TrainerOptions t;
  TrainModelOptions& o = t.model;
  o.suppression.min_responses = c.min_responses;
  auto fence = ParseSeFence(c.se_fence);
  if (!fence) return Unexpected(fence.error());
  o.suppression.exclude_se_outliers = fence->has_value();
  if (*fence) o.suppression.fence_multiplier = **fence;
  auto labels = ParseBinLabels(c.bin_labels);
  if (!labels) return Unexpected(labels.error());
  for (auto& [k, names] : *labels) o.rebin.labels[k] = std::move(names);
  o.rebin.k_max = c.k_max;
  o.rebin.alpha = c.alpha;
  auto m = ParsePvlM(c.pvl_m);
  if (!m) return Unexpected(m.error());
  o.pvl.m = *m;
  o.pvl.n = c.pvl_n;
  o.pvl.t = c.pvl_t;
  if (c.pvl_r != "auto") o.pvl.r = std::stod(c.pvl_r);  // Validate() checked the syntax
  auto scaling = ParseScalingMethod(c.scaling);
  if (!scaling) return Unexpected(scaling.error());
  o.scaling = *scaling;
  o.min_confidence = c.min_confidence;
  t.debounce.quiet = duration_cast<Debouncer::Clock::duration>(Seconds(c.retrain_quiet_s));
  t.debounce.max_staleness =
      duration_cast<Debouncer::Clock::duration>(Seconds(c.retrain_max_staleness_s));
  if (Status s = t.Validate(); !s.ok()) return Unexpected(s);
  return t;
}

HttpServerOptions HttpOptionsFrom(const ServeConfig& c) {
  HttpServerOptions o;
  o.threads = c.threads;
  o.max_queued = c.max_queued;
  o.keep_alive_max_count = c.keep_alive_max_count;
  o.keep_alive_timeout = std::chrono::seconds(c.keep_alive_timeout_s);
  o.read_timeout = std::chrono::seconds(c.read_timeout_s);
  o.write_timeout = std::chrono::seconds(c.write_timeout_s);
  o.max_body_bytes = c.max_body_bytes;
  return o;
}

RigCacheOptions RigCacheOptionsFrom(const ServeConfig& c) {
  RigCacheOptions o;
  o.max_bytes = static_cast<std::size_t>(c.rig_cache_mb * 1024 * 1024);
  return o;
}

Result<std::shared_ptr<const TokenStore>> TokensFrom(const ServeConfig& c) {
  auto tokens = std::make_shared<TokenStore>();
  for (const std::string& spec : c.tokens) {
    if (Status s = tokens->AddFromSpec(spec, "--token/SMILED_TOKENS"); !s.ok()) {
      return Unexpected(s);
    }
  }
  if (!c.tokens_file.empty()) {
    if (Status s = tokens->AddFromFile(c.tokens_file); !s.ok()) return Unexpected(s);
  }
  return std::shared_ptr<const TokenStore>(std::move(tokens));
}

int Fail(const std::string& what, const Status& status) {
  spdlog::critical("{}: {}", what, status.ToString());
  return 1;
}

// The routes `serve` registers on a primary, from a server that never binds.
std::vector<RouteInfo> PrimaryRoutes() {
  ServeConfig config;
  HttpServer server(HttpOptionsFrom(config), std::make_shared<Metrics>());
  ApiContext context{&config,     nullptr, nullptr, nullptr, nullptr, std::make_shared<Metrics>(),
                     SeedSource{}};
  RegisterAllRoutes(server, context);
  return server.Routes();
}

// Serves until SIGTERM/SIGINT (`stop`; a signal that came before returns at once); returns
// the exit code.
int ListenUntilSignalled(HttpServer& server, const ServeConfig& config, StopHooks& stop) {
  if (Status s = server.Bind(config.bind, config.port); !s.ok()) return Fail("cannot listen", s);
  const StopHooks::Handle hook = stop.Add([&server] {
    Model::CancelTradeoffs();  // a running trade-off curve stops at its next fold
    server.Stop();
  });
  spdlog::info("smiled {} listening on http://{}:{}", SMILED_VERSION, config.bind, server.port());
  if (Status s = server.Listen(); !s.ok()) return Fail("server", s);
  return 0;
}

// `serve --replica-of URL` (DESIGN §10): no database; the model comes from the primary's
// snapshots; routes that need the database answer 421 (server/replica/replica_routes.h).
int RunReplica(const ServeConfig& config, const std::shared_ptr<const TokenStore>& tokens,
               StopHooks& stop) {
  PrimaryClientOptions client_options;
  client_options.base_url = config.replica_of;
  client_options.token = config.replica_token;
  auto client = PrimaryClient::Create(client_options);
  if (!client) return Fail("invalid configuration", client.error());
  ReplicaOptions options;
  options.primary = client_options;
  options.poll = duration_cast<std::chrono::milliseconds>(Seconds(config.replica_poll_s));
  // Backoff after failures: doubling from the poll interval up to 8 polls (at most 60 s).
  options.max_backoff =
      std::max(options.poll, std::min(options.poll * 8, std::chrono::milliseconds(60000)));
  if (Status s = options.Validate(); !s.ok()) return Fail("invalid configuration", s);

  auto metrics = std::make_shared<Metrics>();
  // Versions and rigs this replica does not hold come from the primary (requests start
  // after `replica` is built, so the loaders never see it null).
  std::unique_ptr<Replica> replica;
  ModelRegistry models(
      ModelRegistryOptions{}, [&replica](std::int64_t v) { return replica->FetchVersion(v); },
      metrics);
  RigCache rigs([&replica](const std::string& id) { return replica->FetchRig(id); }, metrics,
                RigCacheOptionsFrom(config));
  replica =
      std::make_unique<Replica>(options, std::move(*client), models, metrics, SystemClock(), &rigs);
  spdlog::info("replica of {} (no database; checks every {:.1f} s)", replica->primary(),
               config.replica_poll_s);

  HttpServer server(HttpOptionsFrom(config), metrics);
  server.SetTokens(tokens);
  RegisterReplicaRoutes(server, ReplicaRoutesContext{replica.get(), &models, config.max_body_bytes},
                        PrimaryRoutes());
  // The shared groups after the replica's own routes, which shadow every handler that
  // would need the (absent) store or rig cache.
  ApiContext context{&config, nullptr, &models, nullptr, &rigs, metrics, RandomSeedSource()};
  RegisterAllRoutes(server, context);
  replica->Start();
  const int code = ListenUntilSignalled(server, config, stop);
  replica->Stop();
  if (code == 0) spdlog::info("stopped cleanly");
  return code;
}

}  // namespace

void RegisterAllRoutes(HttpServer& server, const ApiContext& context) {
  RegisterOpsRoutes(server, context);
  RegisterIngestRoutes(server, context);
  RegisterModelRoutes(server, context);
  RegisterPredictRoutes(server, context);
  RegisterCalibrationRoutes(server, context);
  RegisterRigRoutes(server, context);
  RegisterWebRoutes(server);
}

int RunServe(const ServeConfig& config) {
  if (Status s = ConfigureLogging(config.log_format, config.log_level); !s.ok()) {
    std::fprintf(stderr, "smiled: %s\n", s.ToString().c_str());
    return 2;
  }
  if (Status s = config.Validate(); !s.ok()) return Fail("invalid configuration", s);
  auto trainer_options = TrainerOptionsFrom(config);
  if (!trainer_options) return Fail("invalid configuration", trainer_options.error());
  auto tokens = TokensFrom(config);
  if (!tokens) return Fail("invalid tokens", tokens.error());
  // Refuse an unsafe bind before touching the database.
  if (Status s = CheckBindSecurity(config.bind, **tokens); !s.ok()) {
    return Fail("refusing to start", s);
  }
  Model::SetMaxConcurrentTradeoffs(config.tradeoff_concurrency);
  Model::SetWarmUpTradeoffs(config.tradeoff_warm_up);
  // Before the start-up work: a signal during a start-up training cancels it (and is not
  // ignored, as it would be without a handler in a container's PID 1).
  auto stop = StopHooks::Start();
  if (!stop) return Fail("signal handling", stop.error());
  if (config.replica()) return RunReplica(config, *tokens, **stop);

  storage::StoreOptions store_options;
  store_options.path = config.db_path;
  auto sync = storage::ParseSynchronous(config.synchronous);
  if (!sync) return Fail("invalid configuration", sync.error());
  store_options.synchronous = *sync;
  auto store = storage::Store::Open(store_options);
  if (!store) return Fail("cannot open the database " + config.db_path, store.error());
  spdlog::info("database {} (synchronous={}, schema {} -> {})", config.db_path, config.synchronous,
               (*store)->open_report().migrations.from_version,
               (*store)->open_report().migrations.to_version);

  if (config.demo) {
    simulate::SimulationOptions sim;
    sim.seed = config.demo_seed;
    auto survey = simulate::Simulate(sim);
    if (!survey) return Fail("demo data", survey.error());
    auto seeded = simulate::SeedIfEmpty(**store, *survey);
    if (!seeded) return Fail("seeding the demo data", seeded.error());
    if (seeded->seeded) {
      spdlog::info("seeded the SIMULATED demo survey: {} faces, {} responses", seeded->faces,
                   seeded->accepted);
    } else {
      spdlog::info("demo data not seeded: {}", seeded->reason);
    }
  }

  if (config.seed_sweep) {
    auto sweep = simulate::SeedSweep(**store);
    if (!sweep) return Fail("seeding the stimulus sweep", sweep.error());
    spdlog::info("stimulus sweep: {} face(s) added, {} already stored", sweep->created,
                 sweep->kept);
  }

  auto metrics = std::make_shared<Metrics>();
  storage::Store& db = **store;
  ModelRegistry models(ModelRegistryOptions{}, StoreVersionLoader(db), metrics);
  Trainer trainer(db, models, *trainer_options, metrics, SystemClock());
  const StopHooks::Handle cancel_training = (*stop)->Add([&trainer] { trainer.Cancel(); });
  if (Status s = trainer.RestoreLatest(); !s.ok()) return Fail("reading model versions", s);
  if ((*stop)->stopping()) {
    // Signalled during the model load (a few seconds at 2,000 faces): nothing to finish.
  } else if (!models.Current()) {
    // A failure here is logged and reported (GET /readyz); the process serves on.
    const TrainingAttempt a = trainer.RetrainNow("startup");
    if (a.outcome != TrainOutcome::kPublished && a.outcome != TrainOutcome::kCancelled) {
      spdlog::warn("no model yet ({}): generation answers 503 until enough data arrive", a.reason);
    }
  } else {
    trainer.NotifyIngest();  // catch up with data stored after the last training, if any
  }

  RigCache rigs(db, metrics, RigCacheOptionsFrom(config));
  ApiContext context{&config, &db, &models, &trainer, &rigs, metrics, RandomSeedSource()};
  HttpServer server(HttpOptionsFrom(config), metrics);
  server.SetTokens(*tokens);
  RegisterAllRoutes(server, context);
  // Signalled during the start-up work: stop without binding.
  const int code = (*stop)->stopping() ? 0 : ListenUntilSignalled(server, config, **stop);
  trainer.Stop();
  (*store)->Close();
  if (code == 0) spdlog::info("stopped cleanly");
  return code;
}

int RunMigrate(const std::string& db_path) {
  storage::StoreOptions options;
  options.path = db_path;
  auto report = storage::MigrateDatabase(options);
  if (!report) {
    std::fprintf(stderr, "smiled migrate: %s\n", report.error().ToString().c_str());
    return 1;
  }
  std::printf("%s: schema version %lld -> %lld (%zu migration(s) applied)\n", db_path.c_str(),
              static_cast<long long>(report->migrations.from_version),
              static_cast<long long>(report->migrations.to_version),
              report->migrations.applied.size());
  return 0;
}

namespace {
// `smiled simulate --fidelity`: trains as the trainer would (default options, c from the
// flag) and prints the fidelity table.
int PrintFidelity(const simulate::SimulatedSurvey& survey, const SimulateConfig& config) {
  TrainModelOptions options;
  options.min_confidence = config.min_confidence;
  if (Status s = options.Validate(); !s.ok()) {
    std::fprintf(stderr, "smiled simulate: %s\n", s.ToString().c_str());
    return 2;
  }
  auto model = simulate::TrainOnSurvey(survey, options);
  if (!model) {
    std::fprintf(stderr, "smiled simulate: %s\n", model.error().ToString().c_str());
    return 1;
  }
  simulate::FidelityOptions fidelity;
  fidelity.min_confidence = config.min_confidence;
  fidelity.samples = config.samples;
  auto report = simulate::MeasureFidelity(**model, fidelity);
  if (!report) {
    std::fprintf(stderr, "smiled simulate: %s\n", report.error().ToString().c_str());
    return report.error().code() == StatusCode::kInvalidArgument ? 2 : 1;
  }
  const std::string text = simulate::RenderFidelity(*report);
  std::fwrite(text.data(), 1, text.size(), stdout);
  return 0;
}
// `smiled simulate --policy`: the survey loop on a scratch database, checkpoints to stdout.
int PrintSurveyLoop(const SimulateConfig& config) {
  namespace fs = std::filesystem;
  std::string dir = (fs::temp_directory_path() / "smiled-simulate-XXXXXX").string();
  if (mkdtemp(dir.data()) == nullptr) {
    std::fprintf(stderr, "smiled simulate: cannot create a scratch directory\n");
    return 1;
  }
  simulate::SurveyLoopOptions o;
  o.policy = config.policy;
  o.responses = config.responses;
  o.retrain_every = config.retrain_every;
  o.checkpoints = config.checkpoints;
  o.seed = config.seed;
  o.adaptive.sweep_share = config.sweep_share;
  o.adaptive.max_faces = config.adaptive_max_faces;
  o.adaptive.faces_per_model = config.adaptive_faces_per_model;
  o.adaptive.min_distance = config.adaptive_min_distance;
  o.fidelity.min_confidence = config.min_confidence;
  o.fidelity.samples = config.samples;
  o.training.min_confidence = config.min_confidence;
  o.db_path = dir + "/loop.db";
  int rc = 0;
  if (auto rule = ParseAcquisitionRule(config.adaptive_rule)) {
    o.adaptive.rule = *rule;
    auto result = simulate::RunSurveyLoop(o, [&](const simulate::SurveyLoopCheckpoint& c) {
      const std::string text = simulate::RenderCheckpoint(config.policy, c);
      std::fwrite(text.data(), 1, text.size(), stdout);
      std::fflush(stdout);
    });
    if (!result) {
      std::fprintf(stderr, "smiled simulate: %s\n", result.error().ToString().c_str());
      rc = result.error().code() == StatusCode::kInvalidArgument ? 2 : 1;
    }
  } else {
    std::fprintf(stderr, "smiled simulate: --adaptive-rule: %s\n", rule.error().ToString().c_str());
    rc = 2;
  }
  std::error_code ec;
  fs::remove_all(dir, ec);
  return rc;
}
}  // namespace

int RunSimulate(const SimulateConfig& config) {
  if (!config.policy.empty()) return PrintSurveyLoop(config);
  simulate::SimulationOptions options;
  options.seed = config.seed;
  options.participants = config.participants;
  options.responses = config.responses;
  auto survey = simulate::Simulate(options);
  if (!survey) {
    std::fprintf(stderr, "smiled simulate: %s\n", survey.error().ToString().c_str());
    return 2;
  }
  if (config.fidelity) return PrintFidelity(*survey, config);
  const std::string json = simulate::RenderSurveyJson(*survey, config.seed);
  std::fwrite(json.data(), 1, json.size(), stdout);
  std::fputc('\n', stdout);
  return 0;
}

int RunPrintRoutes() {
  // The routes are registered exactly as `serve` does, on a server that never binds.
  for (const RouteInfo& r : PrimaryRoutes()) {
    std::printf("%s %s %s\n", r.method.c_str(), r.path_template.c_str(),
                std::string(RoleName(r.role)).c_str());
  }
  return 0;
}

}  // namespace smiled::server
