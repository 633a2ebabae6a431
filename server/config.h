// server/config.h — everything `smiled serve` can be told, with the defaults of DESIGN.
// Filled by main.cpp from flags and SMILED_* environment variables; plain data, validated
// once at start-up (Validate) so the rest of the server can trust it.
#ifndef SMILED_SERVER_CONFIG_H_
#define SMILED_SERVER_CONFIG_H_

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "smiled/status.h"

namespace smiled::server {

struct ServeConfig {
  // --- network (DESIGN §6, §9)
  std::string bind = "127.0.0.1";  // any non-loopback address requires tokens
  int port = 8080;
  std::size_t threads = 8;       // worker pool size
  std::size_t max_queued = 256;  // queued connections beyond this get 503 + Retry-After
  std::size_t keep_alive_max_count = 100;
  int keep_alive_timeout_s = 5;
  int read_timeout_s = 10;
  int write_timeout_s = 10;
  std::size_t max_body_bytes = 8u << 20;  // the largest body any route takes (rig uploads)

  // --- auth: "role:token" entries (admin, ingest, client), from flags, env or a file
  std::vector<std::string> tokens;
  std::string tokens_file;  // one "role:token" per line, '#' comments

  // --- storage (DESIGN §7)
  std::string db_path = "smiled.db";
  std::string synchronous = "FULL";  // FULL: survives power loss; NORMAL: process crashes only
  bool demo = false;                 // seed an empty database with the simulated survey
  std::uint64_t demo_seed = 17002;   // the report's number, TR 17-002
  bool seed_sweep = false;  // add the built-in 4×4×4 sweep faces that are missing (no responses)
  double rig_cache_mb = 256;  // bound of the parsed rigs held in memory (primary and replica)

  // --- replica (DESIGN §10): serve generation from the primary's published snapshots
  std::string replica_of;       // primary base URL (http://host:port); empty = primary mode
  double replica_poll_s = 5.0;  // how often the primary's current version is checked
  std::string replica_token;    // bearer token sent to the primary, when it needs one
  bool replica() const { return !replica_of.empty(); }

  // --- survey (DESIGN §6)
  int quality_min = 1;
  int quality_max = 7;
  std::vector<std::string> intents = {"happy",     "sad",       "angry",   "fearful",
                                      "disgusted", "surprised", "neutral", "other"};
  std::size_t max_batch = 1000;  // responses per POST /v1/responses

  // --- adaptive survey (DESIGN §12)
  // sweep: GET /v1/survey/next hands out the least-rated face the participant has not rated
  // (DESIGN §6). adaptive: the same until a model with a perception model is served; then
  // the face (existing, or a new stimulus it creates) where a rating teaches the model most
  // (smiled/acquisition.h), with `survey_sweep_share` of picks kept on the sweep.
  // The default is sweep: on the simulator (tests/bench/adaptive_bench.sh) the adaptive
  // policy at 4,000 responses is not yet at least as good as the sweep at 10,000 at every
  // level (server/survey/adaptive_survey.h gives the figures), so it is opt-in until it is.
  std::string survey_policy = "sweep";
  double survey_sweep_share = 0.2;  // in [0, 1]
  // How long a face handed out by survey/next stays out of the participant's other
  // hand-outs when it is not rated (s, (0, 86400]; server/survey/survey_handouts.h).
  double survey_lease_s = 600.0;
  int adaptive_max_faces = 64;                      // adaptive stimuli at most, in [0, 10000]
  int adaptive_faces_per_model = 8;                 // new stimuli per model version, 1..10000
  double adaptive_min_distance = 0.08;              // between any two stimuli, box units, in [0, 1]
  std::string adaptive_rule = "misclassification";  // misclassification | straddle
  int adaptive_candidates = 512;                    // points scored per request, 16..8192

  // --- training (DESIGN §3, §4)
  int min_responses = 5;
  std::string se_fence = "1.5";  // se-outlier fence Q3 + x·IQR (DESIGN §3), or "off"
  // Bin labels for a k, as "K=low,...,high" (one entry per k); k without an entry keeps
  // the built-in labels (k <= 4) or gets bin0, bin1, ...
  std::vector<std::string> bin_labels;
  double alpha = 0.001;
  int k_max = 4;
  // "positives" (the default rule, smiled/pvl.h DefaultM: each level keeps
  // max(8, ceil(positives / 4))) or a fixed integer >= 1, kept as given.
  std::string pvl_m = "positives";
  int pvl_n = 6;
  double pvl_t = 0.3;
  std::string pvl_r = "auto";             // "auto" or a positive number
  std::string scaling = "minmax";         // minmax | zscore | none
  double retrain_quiet_s = 2.0;           // debounce: train this long after the last ingest
  double retrain_max_staleness_s = 30.0;  // ... but never later than this after the first
  // Default min_confidence c of generation (DESIGN §11), in [0, 1): region = pvl keeps the
  // points of PVL whose confidence of the requested level is at least c.
  double min_confidence = 0.9;
  // Trade-off curves not yet cached that are computed at once, over the whole process (each
  // costs about a second of CPU at 2,000 faces); beyond that GET /v1/model/tradeoff and
  // m = auto wait for a slot (first come, first served, 15 s), with at most 3 requests per
  // slot in progress, then get 503 (server/model/model.cpp).
  int tradeoff_concurrency = 1;
  // Each published (or restored) model computes its default curves in the background, so
  // GET /v1/model/tradeoff?level= and m = auto find them cached (issue 13: the dashboard
  // never waits on them). It costs each publish about 1.5 s of CPU per level at 2,000
  // faces (retrain_bench BM_ServedTradeoff) and holds one of the tradeoff_concurrency slots
  // per curve, so a request for another curve waits at most one curve. --no-tradeoff-warm-up
  // turns it off.
  bool tradeoff_warm_up = true;

  // --- logging
  std::string log_format = "text";  // text | json
  std::string log_level = "info";   // trace | debug | info | warn | error

  // Returns the first inconsistency, naming the flag.
  Status Validate() const;
};

// --se-fence: the fence multiplier, or nullopt for "off". Errors name --se-fence.
Result<std::optional<double>> ParseSeFence(const std::string& text);
// --pvl-m: nullopt for "positives" (the default rule), else the integer (>= 1, at most
// 1000000). Errors name --pvl-m.
Result<std::optional<int>> ParsePvlM(const std::string& text);
// --bin-labels entries → k → labels (syntax only; RebinOptions::Validate checks the rest).
// Errors name --bin-labels.
Result<std::map<std::int64_t, std::vector<std::string>>> ParseBinLabels(
    const std::vector<std::string>& specs);

}  // namespace smiled::server

#endif  // SMILED_SERVER_CONFIG_H_
