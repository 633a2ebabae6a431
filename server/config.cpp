#include "server/config.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <string>

#include <fmt/format.h>

#include "smiled/selection_test.h"

namespace smiled::server {
namespace {

bool OneOf(const std::string& value, std::initializer_list<const char*> allowed) {
  return std::any_of(allowed.begin(), allowed.end(), [&](const char* a) { return value == a; });
}

}  // namespace

Result<std::optional<double>> ParseSeFence(const std::string& text) {
  if (text == "off") return std::optional<double>();
  char* end = nullptr;
  const double x = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || !std::isfinite(x) || x <= 0.0) {
    return Unexpected(Status::InvalidArgument("must be a positive number or 'off'", "--se-fence"));
  }
  return std::optional<double>(x);
}

Result<std::optional<int>> ParsePvlM(const std::string& text) {
  if (text == "positives") return std::optional<int>();
  char* end = nullptr;
  const long m = std::strtol(text.c_str(), &end, 10);
  if (text.empty() || *end != '\0' || m < 1 || m > 1000000) {
    return Unexpected(Status::InvalidArgument(
        "must be 'positives' (the default rule) or an integer in [1, 1000000]", "--pvl-m"));
  }
  return std::optional<int>(static_cast<int>(m));
}

Result<std::map<std::int64_t, std::vector<std::string>>> ParseBinLabels(
    const std::vector<std::string>& specs) {
  std::map<std::int64_t, std::vector<std::string>> out;
  for (const std::string& spec : specs) {
    const std::size_t eq = spec.find('=');
    char* end = nullptr;
    const long k = eq == std::string::npos ? 0 : std::strtol(spec.c_str(), &end, 10);
    if (eq == std::string::npos || end != spec.c_str() + eq || k < 2 || k > 16) {
      return Unexpected(Status::InvalidArgument(
          "'" + spec + "': expected K=label,label,... with K in 2..16", "--bin-labels"));
    }
    std::vector<std::string> labels;
    std::size_t from = eq + 1;
    for (;;) {
      const std::size_t comma = spec.find(',', from);
      labels.push_back(spec.substr(from, comma == std::string::npos ? comma : comma - from));
      if (comma == std::string::npos) break;
      from = comma + 1;
    }
    if (!out.emplace(k, std::move(labels)).second) {
      return Unexpected(
          Status::InvalidArgument("k " + std::to_string(k) + " given twice", "--bin-labels"));
    }
  }
  return out;
}

Status ServeConfig::Validate() const {
  if (port < 0 || port > 65535) return Status::InvalidArgument("must be 0..65535", "--port");
  if (threads < 1 || threads > 1024) {
    return Status::InvalidArgument("must be 1..1024", "--threads");
  }
  if (max_queued < 1) return Status::InvalidArgument("must be at least 1", "--max-queued");
  if (max_body_bytes < 1024) {
    return Status::InvalidArgument("must be at least 1024", "--max-body-bytes");
  }
  if (!(rig_cache_mb >= 0 && rig_cache_mb <= 1048576)) {
    return Status::InvalidArgument("must be 0..1048576 MiB", "--rig-cache-mb");
  }
  if (replica()) {
    if (replica_of.rfind("http://", 0) != 0 && replica_of.rfind("https://", 0) != 0) {
      return Status::InvalidArgument("must be an http:// or https:// URL", "--replica-of");
    }
    if (!(replica_poll_s >= 0.1 && replica_poll_s <= 3600.0)) {
      return Status::InvalidArgument("must be 0.1..3600 seconds", "--replica-poll");
    }
    if (demo) return Status::InvalidArgument("a replica has no database to seed", "--demo");
    if (seed_sweep) {
      return Status::InvalidArgument("a replica has no database to seed", "--seed-sweep");
    }
  }
  if (db_path.empty()) return Status::InvalidArgument("must not be empty", "--db");
  if (!OneOf(synchronous, {"FULL", "NORMAL", "EXTRA"})) {
    return Status::InvalidArgument("must be FULL, NORMAL or EXTRA", "--synchronous");
  }
  if (quality_min >= quality_max) {
    return Status::InvalidArgument("--quality-min must be below --quality-max", "--quality-min");
  }
  if (intents.empty()) return Status::InvalidArgument("must list at least one", "--intents");
  if (max_batch < 1 || max_batch > 100000) {
    return Status::InvalidArgument("must be 1..100000", "--max-batch");
  }
  if (min_responses < 2) {
    return Status::InvalidArgument("must be at least 2 (an sd needs two)", "--min-responses");
  }
  if (auto fence = ParseSeFence(se_fence); !fence) return fence.error();
  if (auto labels = ParseBinLabels(bin_labels); !labels) return labels.error();
  if (!(alpha > 0.0 && alpha < 1.0)) return Status::InvalidArgument("must be in (0,1)", "--alpha");
  // k is chosen by selection-aware Monte Carlo tests of B draws (smiled/selection_test.h),
  // whose smallest p-value is 1 / (B + 1): below that no k could ever be significant, and the
  // service would start and never publish a model (issue 19).
  if (const std::int64_t draws = SelectionTestOptions{}.draws;
      alpha * static_cast<double>(draws + 1) < 1.0) {
    return Status::InvalidArgument(
        fmt::format("must be at least 1/(B + 1) = {:g}: k is chosen by Monte Carlo tests of "
                    "B = {} draws, whose smallest p-value is 1/(B + 1), so a smaller alpha "
                    "makes every k insignificant and no model is ever published",
                    1.0 / static_cast<double>(draws + 1), draws),
        "--alpha");
  }
  if (k_max < 2 || k_max > 16) return Status::InvalidArgument("must be 2..16", "--k-max");
  if (auto m = ParsePvlM(pvl_m); !m) return m.error();
  if (pvl_n < 1) return Status::InvalidArgument("must be at least 1", "--pvl-n");
  if (!(pvl_t >= 0.0 && pvl_t <= 1.0))
    return Status::InvalidArgument("must be in [0,1]", "--pvl-t");
  if (pvl_r != "auto") {
    char* end = nullptr;
    const double r = std::strtod(pvl_r.c_str(), &end);
    if (end == pvl_r.c_str() || *end != '\0' || !std::isfinite(r) || r <= 0.0) {
      return Status::InvalidArgument("must be 'auto' or a positive number", "--pvl-r");
    }
  }
  if (!OneOf(scaling, {"minmax", "zscore", "none"})) {
    return Status::InvalidArgument("must be minmax, zscore or none", "--scaling");
  }
  if (!(retrain_quiet_s >= 0.0) || !(retrain_max_staleness_s >= retrain_quiet_s)) {
    return Status::InvalidArgument("need 0 <= quiet <= max staleness", "--retrain-quiet");
  }
  if (!(min_confidence >= 0.0 && min_confidence < 1.0)) {
    return Status::InvalidArgument("must be in [0,1)", "--min-confidence");
  }
  if (tradeoff_concurrency < 1 || tradeoff_concurrency > 64) {
    return Status::InvalidArgument("must be 1..64", "--tradeoff-concurrency");
  }
  if (!OneOf(survey_policy, {"sweep", "adaptive"})) {
    return Status::InvalidArgument("must be sweep or adaptive", "--survey-policy");
  }
  if (!(survey_sweep_share >= 0.0 && survey_sweep_share <= 1.0)) {
    return Status::InvalidArgument("must be in [0,1]", "--survey-sweep-share");
  }
  if (!(survey_lease_s > 0.0 && survey_lease_s <= 86400.0)) {
    return Status::InvalidArgument("must be in (0, 86400] seconds", "--survey-lease");
  }
  if (adaptive_max_faces < 0 || adaptive_max_faces > 10000) {
    return Status::InvalidArgument("must be 0..10000", "--adaptive-max-faces");
  }
  if (adaptive_faces_per_model < 1 || adaptive_faces_per_model > 10000) {
    return Status::InvalidArgument("must be 1..10000", "--adaptive-faces-per-model");
  }
  if (!(adaptive_min_distance >= 0.0 && adaptive_min_distance <= 1.0)) {
    return Status::InvalidArgument("must be in [0,1]", "--adaptive-min-distance");
  }
  if (!OneOf(adaptive_rule, {"misclassification", "straddle"})) {
    return Status::InvalidArgument("must be misclassification or straddle", "--adaptive-rule");
  }
  if (adaptive_candidates < 16 || adaptive_candidates > 8192) {
    return Status::InvalidArgument("must be 16..8192", "--adaptive-candidates");
  }
  if (!OneOf(log_format, {"text", "json"})) {
    return Status::InvalidArgument("must be text or json", "--log-format");
  }
  if (!OneOf(log_level, {"trace", "debug", "info", "warn", "error", "critical", "off"})) {
    return Status::InvalidArgument("must be trace, debug, info, warn, error", "--log-level");
  }
  return Status::Ok();
}

}  // namespace smiled::server
