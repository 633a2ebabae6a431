// server/model/model.h — one published model version: what the trainer decided (bins,
// ANOVA, post-hoc, PVL reports; the JSON document of GET /v1/model) and the runtime that
// generation needs (per-level PVL classifiers with their sampling covers).
//
// A Model is built either by the trainer (ModelDocument from a training run) or from a
// persisted document (restart, pinned `model_version`); both paths go through
// Model::Create(document), so a restored version samples byte-identically to the original
// (DESIGN §4: same model version + parameters + seed => the same points).
//
// Thread-safety: immutable after Create except an internal cache of classifiers built
// for non-default PVL parameters, which is guarded by its own mutex; every const method
// may be called from any number of threads.
#ifndef SMILED_SERVER_MODEL_MODEL_H_
#define SMILED_SERVER_MODEL_MODEL_H_

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "smiled/features.h"
#include "smiled/pvl.h"
#include "smiled/sampler.h"
#include "smiled/scaling.h"
#include "smiled/status.h"
#include "smiled/tradeoff.h"

namespace smiled::server {

// A face the model was trained on.
struct ModelFace {
  std::string id;
  double features[3] = {0, 0, 0};  // raw units, kFeatureNames order
  double mean = 0.0;               // mean quality rating
  int bin = 0;                     // bin index
};

// Everything a model version is rebuilt from, plus what it reports. `json` is the
// complete GET /v1/model document; the other fields are parsed from (or written into) it.
struct ModelDocument {
  std::int64_t version = 0;
  std::string created_at;
  std::string fingerprint;
  std::vector<std::string> labels;  // bin labels, index order
  std::vector<ModelFace> faces;     // used faces
  Scaling scaling;
  PvlOptions pvl_defaults;  // m, n, t, r (unset = auto), r_auto_factor
  std::string json;
};

// Per-request PVL parameters (GET /v1/smiles?m=&r=&n=&t=); unset = the model's default.
struct PvlOverrides {
  std::optional<int> m;
  std::optional<double> r;
  std::optional<int> n;
  std::optional<double> t;
  bool r_auto = false;  // r = auto requested explicitly (overrides a fixed default r)
  bool m_auto = false;  // m = auto: resolved by Model::AutoM before sampling
  bool empty() const { return !m && !r && !n && !t && !r_auto && !m_auto; }
};

// Default hold-one-out precision floor of m = auto and of GET /v1/model/tradeoff.
inline constexpr double kDefaultPrecisionFloor = 0.9;

struct SmilesResult {
  int level = 0;
  std::string label;
  PvlParams params;
  bool m_auto = false;  // params.m was chosen by m = auto
  std::uint64_t seed = 0;
  std::vector<std::array<double, 3>> points;  // raw units
  double acceptance_rate = 0.0;
  std::size_t proposals = 0;
};

class Model {
 public:
  // Validates the document and builds the runtime (classifier + cover per level at the
  // default parameters). Errors: InvalidArgument/DataLoss when the document is inconsistent;
  // the PVL errors (e.g. r = auto with too few faces).
  // `render`, when given, writes document.json from the built model (the trainer: the
  // per-level PVL reports come from the classifiers built here, so PVL is trained once per
  // model); without it, document.json is kept as given (a persisted document).
  using Renderer = std::function<std::string(const Model&)>;
  static Result<std::shared_ptr<const Model>> Create(ModelDocument document,
                                                     const Renderer& render = nullptr);

  std::int64_t version() const { return doc_.version; }
  const std::string& created_at() const { return doc_.created_at; }
  const std::string& fingerprint() const { return doc_.fingerprint; }
  const std::string& json() const { return doc_.json; }
  const std::vector<std::string>& labels() const { return doc_.labels; }
  const ModelDocument& document() const { return doc_; }
  const PvlData& data() const { return data_; }
  const Scaling& scaling() const { return doc_.scaling; }
  // The default parameters with r resolved (level 0's classifier's params).
  PvlParams default_params() const;
  // What training `level`'s classifier at the default parameters found (margins, kept).
  const PvlLevelReport& level_report(int level) const;

  // A level given as a label ("High", case-insensitive) or a bin index ("3").
  // Errors: InvalidArgument naming field "level" and listing the valid values.
  Result<int> ResolveLevel(std::string_view level) const;

  // `count` points uniform over the level's positive region. Errors: InvalidArgument for
  // bad overrides (field "m", "r", "n", "t"); FailedPrecondition when the region is empty
  // (the message names the parameters); Unavailable if sampling hit its attempt cap.
  Result<SmilesResult> Sample(int level, std::size_t count, std::uint64_t seed,
                              const PvlOverrides& overrides) const;

  // The parameters `overrides` resolve to for `level` (r = auto resolved). Errors: as Sample.
  Result<PvlParams> Params(int level, const PvlOverrides& overrides) const;

  // Whether facial-space point `raw` (raw units) is in `level`'s positive region.
  Result<bool> Predict(int level, const double raw[3], const PvlOverrides& overrides) const;

  // The precision–variety curve (DESIGN §4). Results are cached per arguments. A cache
  // miss costs up to seconds of CPU for wide m ranges, so at most MaxConcurrentTradeoffs()
  // are computed at once in the process (over every Model): beyond that, Unavailable (a 503
  // + Retry-After), so tradeoff requests cannot hold every worker.
  //
  // SetMaxConcurrentTradeoffs is a process-wide setting (--tradeoff-concurrency), made by
  // app.cpp before the server starts; n is clamped to [1, 64]. Thread-safe.
  static void SetMaxConcurrentTradeoffs(int n);
  static int MaxConcurrentTradeoffs();
  static constexpr int kAutoMMax = 100;  // m = auto searches 1..min(positives, this)
  Result<std::shared_ptr<const TradeoffResult>> Tradeoff(int level, int m_min, int m_max,
                                                         const PvlOverrides& overrides,
                                                         double precision_floor) const;
  // m = auto (DESIGN §4): the largest-variety m in 1..min(positives, 100) whose hold-one-out
  // precision is at least `precision_floor`, from the (cached) trade-off curve. Errors: as
  // Tradeoff; FailedPrecondition when no m reaches the floor.
  Result<int> AutoM(int level, const PvlOverrides& overrides, double precision_floor) const;

 private:
  struct LevelRuntime {
    PvlClassifier classifier;
    PvlCover cover;
  };
  Model(ModelDocument doc, PvlData data) : doc_(std::move(doc)), data_(std::move(data)) {}
  Result<PvlOptions> Resolve(const PvlOverrides& overrides) const;
  Result<std::shared_ptr<const LevelRuntime>> Runtime(int level, const PvlOverrides& o) const;

  ModelDocument doc_;
  PvlData data_;
  std::vector<std::shared_ptr<const LevelRuntime>> defaults_;  // one per level

  // Classifiers for non-default parameters, least recently used last.
  static constexpr std::size_t kCacheCapacity = 64;
  mutable std::mutex cache_mu_;
  mutable std::list<std::pair<std::string, std::shared_ptr<const LevelRuntime>>>
      runtime_cache_;  // GUARDED_BY(cache_mu_)
  mutable std::map<std::string, std::shared_ptr<const TradeoffResult>>
      tradeoff_cache_;  // GUARDED_BY(cache_mu_)
};

}  // namespace smiled::server

#endif  // SMILED_SERVER_MODEL_MODEL_H_
