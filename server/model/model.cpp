#include "server/model/model.h"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <charconv>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <optional>
#include <utility>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace smiled::server {
namespace {

std::string Lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

// A cache key that distinguishes every parameter set bit for bit.
std::string Key(int level, const PvlOptions& o) {
  return fmt::format("{}|{}|{}|{}|{}", level, MKey(o), o.r ? fmt::format("{:a}", *o.r) : "auto",
                     o.n, fmt::format("{:a}", o.t));
}

}  // namespace

Result<std::shared_ptr<const Model>> Model::Create(ModelDocument document, const Renderer& render,
                                                   const std::function<bool()>& cancelled) {
  const auto stopped = [&cancelled] { return cancelled && cancelled(); };
  const auto cancelled_status = [] {
    return Unexpected(Status::Unavailable("cancelled: the model was not finished"));
  };
  if (document.labels.size() < 1) {
    return Unexpected(Status::InvalidArgument("a model needs at least one bin", "bins"));
  }
  if (Status s = document.pvl_defaults.Validate(); !s.ok()) return Unexpected(s);
  PvlDataset dataset;
  const auto rows = static_cast<Eigen::Index>(document.faces.size());
  dataset.features.resize(rows, 3);
  dataset.ids.reserve(document.faces.size());
  dataset.labels.reserve(document.faces.size());
  for (Eigen::Index i = 0; i < rows; ++i) {
    const ModelFace& f = document.faces[static_cast<std::size_t>(i)];
    dataset.ids.push_back(f.id);
    dataset.labels.push_back(f.bin);
    for (int j = 0; j < 3; ++j) dataset.features(i, j) = f.features[j];
  }
  dataset.num_levels = static_cast<int>(document.labels.size());
  dataset.scaling = document.scaling;
  auto data = PvlData::Create(std::move(dataset));
  if (!data) return Unexpected(data.error().WithFieldPrefix("faces"));

  std::shared_ptr<Model> model(new Model(std::move(document), std::move(*data)));
  model->building_cancelled_ = cancelled;
  for (int level = 0; level < model->data_.num_levels(); ++level) {
    if (stopped()) return cancelled_status();
    auto classifier = PvlClassifier::Train(model->data_, level, model->doc_.pvl_defaults);
    if (!classifier) return Unexpected(classifier.error());
    auto cover = PvlCover::Build(*classifier);
    if (!cover) return Unexpected(cover.error());
    model->defaults_.push_back(std::make_shared<const LevelRuntime>(
        LevelRuntime{std::move(*classifier), std::move(*cover)}));
  }
  if (Status s = model->BuildPerception(); !s.ok()) return Unexpected(s);
  if (render) model->doc_.json = render(*model);
  // A render cut short wrote "estimates unavailable" into the document: not a model.
  if (stopped()) return cancelled_status();
  model->building_cancelled_ = nullptr;
  model->StartWarmUp();
  return std::shared_ptr<const Model>(std::move(model));
}

PvlParams Model::default_params() const { return defaults_.front()->classifier.params(); }

const PvlLevelReport& Model::level_report(int level) const {
  return defaults_.at(static_cast<std::size_t>(level))->classifier.report();
}

Result<int> Model::ResolveLevel(std::string_view level) const {
  const std::string wanted = Lower(level);
  for (std::size_t i = 0; i < doc_.labels.size(); ++i) {
    if (Lower(doc_.labels[i]) == wanted) return static_cast<int>(i);
  }
  int index = -1;
  const char* end = level.data() + level.size();
  auto [ptr, ec] = std::from_chars(level.data(), end, index);
  if (ec == std::errc() && ptr == end && index >= 0 &&
      index < static_cast<int>(doc_.labels.size())) {
    return index;
  }
  std::string valid;
  for (std::size_t i = 0; i < doc_.labels.size(); ++i) {
    valid += fmt::format("{}{} ({})", i ? ", " : "", doc_.labels[i], i);
  }
  return Unexpected(Status::InvalidArgument(
      fmt::format("unknown level '{}'; this model has {}", level, valid), "level"));
}

Result<PvlOptions> Model::Resolve(const PvlOverrides& o) const {
  PvlOptions options = doc_.pvl_defaults;
  if (o.m) options.m = *o.m;
  if (o.r_auto) options.r.reset();
  if (o.r) options.r = *o.r;
  if (o.n) options.n = *o.n;
  if (o.t) options.t = *o.t;
  if (Status s = options.Validate(); !s.ok()) return Unexpected(s);
  return options;
}

Result<std::shared_ptr<const Model::LevelRuntime>> Model::Runtime(int level,
                                                                  const PvlOverrides& o) const {
  if (level < 0 || level >= static_cast<int>(defaults_.size())) {
    return Unexpected(Status::InvalidArgument("level out of range", "level"));
  }
  if (o.empty()) return defaults_[static_cast<std::size_t>(level)];
  auto options = Resolve(o);
  if (!options) return Unexpected(options.error());
  const std::string key = Key(level, *options);
  {
    std::lock_guard lock(cache_mu_);
    for (auto it = runtime_cache_.begin(); it != runtime_cache_.end(); ++it) {
      if (it->first == key) {
        runtime_cache_.splice(runtime_cache_.begin(), runtime_cache_, it);
        return it->second;
      }
    }
  }
  // Built outside the lock: two threads may build the same entry; both are identical.
  auto classifier = PvlClassifier::Train(data_, level, *options);
  if (!classifier) return Unexpected(classifier.error());
  auto cover = PvlCover::Build(*classifier);
  if (!cover) return Unexpected(cover.error());
  auto runtime =
      std::make_shared<const LevelRuntime>(LevelRuntime{std::move(*classifier), std::move(*cover)});
  std::lock_guard lock(cache_mu_);
  runtime_cache_.emplace_front(key, runtime);
  if (runtime_cache_.size() > kCacheCapacity) runtime_cache_.pop_back();
  return runtime;
}

Result<SmilesResult> Model::Sample(int level, std::size_t count, std::uint64_t seed,
                                   const PvlOverrides& overrides,
                                   const Calibration& calibration) const {
  if (Status s = calibration.Validate(); !s.ok()) return Unexpected(s);
  auto runtime = Runtime(level, overrides);
  if (!runtime) return Unexpected(runtime.error());
  const PvlCover& cover = (*runtime)->cover;
  SmilesResult out;
  out.level = level;
  out.label = doc_.labels[static_cast<std::size_t>(level)];
  out.params = (*runtime)->classifier.params();
  out.seed = seed;
  out.calibration = calibration;
  if (!perception_) {
    if (calibration.region == RegionKind::kPerception) {
      return Unexpected(Status::InvalidArgument(
          fmt::format("model version {} has no perception model ({}); region=perception needs "
                      "one",
                      doc_.version, doc_.perception_note),
          "region"));
    }
    if (calibration.min_confidence > 0) {
      out.note = fmt::format(
          "model version {} has no perception model ({}): min_confidence is ignored (c = 0, "
          "the report's region), and points carry no confidence",
          doc_.version, doc_.perception_note);
    }
    out.calibration.min_confidence = 0.0;
  }
  if (cover.stats().empty && calibration.region == RegionKind::kPvl) {
    const PvlParams& p = out.params;
    return Unexpected(Status::FailedPrecondition(fmt::format(
        "the positive region of level {} is empty for m={}, r={}, n={}, t={}: no point of "
        "facial space has n witnesses within r with a vote fraction of at least t; "
        "try a larger m or r, or a smaller n or t",
        out.label, p.m, p.r, p.n, p.t)));
  }
  if (out.calibration.min_confidence > 0 || out.calibration.region != RegionKind::kPvl) {
    return SampleCalibrated(level, count, seed, overrides, std::move(out));
  }
  SampleOptions options;
  options.count = count;
  options.seed = seed;
  auto sampled = SampleExact(cover, options);
  if (!sampled) return Unexpected(sampled.error());
  if (sampled->termination != SampleTermination::kCompleted) {
    // Deterministic for this model, level, parameters and seed: a retry cannot help, so the
    // 422 empty-region (as SampleCalibrated answers), never a 503. The cover proves most
    // empty regions empty (above, in milliseconds); this is the rest, a region too small
    // to be hit.
    const PvlParams& p = out.params;
    return Unexpected(Status::FailedPrecondition(fmt::format(
        "the positive region of level {} is too small to sample for m={}, r={}, n={}, t={} "
        "({}); try a larger m or r, or a smaller n or t",
        out.label, p.m, p.r, p.n, p.t, sampled->message)));
  }
  out.points.reserve(static_cast<std::size_t>(sampled->points.rows()));
  for (Eigen::Index i = 0; i < sampled->points.rows(); ++i) {
    out.points.push_back({sampled->points(i, 0), sampled->points(i, 1), sampled->points(i, 2)});
  }
  out.acceptance_rate = sampled->acceptance_rate;
  out.proposals = sampled->proposals;
  if (perception_) {
    if (Status s = FillPerception(overrides, &out); !s.ok()) return Unexpected(s);
  }
  return out;
}

Result<bool> Model::PvlRegionEmpty(int level, const PvlOverrides& overrides) const {
  auto runtime = Runtime(level, overrides);
  if (!runtime) return Unexpected(runtime.error());
  return (*runtime)->cover.stats().empty;
}

Result<PvlParams> Model::Params(int level, const PvlOverrides& overrides) const {
  auto runtime = Runtime(level, overrides);
  if (!runtime) return Unexpected(runtime.error());
  return (*runtime)->classifier.params();
}

Result<bool> Model::Predict(int level, const double raw[3], const PvlOverrides& overrides) const {
  auto runtime = Runtime(level, overrides);
  if (!runtime) return Unexpected(runtime.error());
  Eigen::VectorXd x(3);
  for (int j = 0; j < 3; ++j) x(j) = raw[j];
  return (*runtime)->classifier.PredictRaw(x);
}

namespace {
// Process-wide (over every Model): the slots of distinct curves being computed, the
// requests past the cache, the bound on them, the shutdown flag, and whether Create
// precomputes the default curves.
//
// A curve costs about a second of CPU at 2,000 faces (issue 19 §3). A request past the
// cache either computes a curve (holding a slot), waits for a slot (first come, first
// served, at most 15 s by default: SetTradeoffWait), or joins the computation of the same curve.
// Together they are at most kTradeoffBlockedPerSlot × slots requests (3 with the default one slot):
// the rest answer 503 at once. So a few concurrent callers (two researchers, m = auto
// beside the warm-up) are served where an immediate 503 refused them, while a flood of
// any curves, the same one included, holds at most 3 of the 8 workers and /healthz stays
// fast.
constexpr int kTradeoffBlockedPerSlot = 3;
struct TradeoffSlots {
  std::mutex mu;
  std::condition_variable cv;
  int running = 0;                  // GUARDED_BY(mu)
  int blocked = 0;                  // GUARDED_BY(mu): requests admitted past the cache
  std::deque<std::uint64_t> queue;  // GUARDED_BY(mu): tickets waiting for a slot, in order
  std::uint64_t next_ticket = 0;    // GUARDED_BY(mu)
};
TradeoffSlots& Slots() {
  static TradeoffSlots slots;
  return slots;
}
std::atomic<int> max_concurrent_tradeoffs{1};
std::atomic<std::int64_t> tradeoff_wait_ms{15'000};
std::atomic<bool> tradeoffs_cancelled{false};
std::atomic<bool> warm_up_tradeoffs{false};

// One admitted request past the cache (see above); ok() false when the bound refused it.
class TradeoffAdmission {
 public:
  TradeoffAdmission() {
    TradeoffSlots& s = Slots();
    std::lock_guard lock(s.mu);
    const int cap = kTradeoffBlockedPerSlot * max_concurrent_tradeoffs.load();
    if (s.blocked >= cap) {
      status_ = Status::Unavailable(fmt::format(
          "busy: {} trade-off requests are already being computed or waiting (at most {}); "
          "retry later",
          s.blocked, cap));
      return;
    }
    ++s.blocked;
    admitted_ = true;
  }
  ~TradeoffAdmission() {
    if (!admitted_) return;
    TradeoffSlots& s = Slots();
    std::lock_guard lock(s.mu);
    --s.blocked;
  }
  TradeoffAdmission(const TradeoffAdmission&) = delete;
  TradeoffAdmission& operator=(const TradeoffAdmission&) = delete;
  const Status& status() const { return status_; }

 private:
  bool admitted_ = false;
  Status status_ = Status::Ok();
};

// Takes a slot in arrival order, waiting at most tradeoff_wait_ms; Unavailable when none
// came, or on shutdown (`stopping`: the Model's own flag, polled, since its destructor
// does not notify).
Status AcquireTradeoffSlot(const std::atomic<bool>& stopping) {
  TradeoffSlots& s = Slots();
  std::unique_lock lock(s.mu);
  const auto stopped = [&] { return tradeoffs_cancelled.load() || stopping.load(); };
  const std::uint64_t ticket = s.next_ticket++;
  s.queue.push_back(ticket);
  const auto mine = [&] {
    return s.queue.front() == ticket && s.running < max_concurrent_tradeoffs.load();
  };
  const std::chrono::milliseconds wait(tradeoff_wait_ms.load());
  const auto deadline = std::chrono::steady_clock::now() + wait;
  while (!mine() && !stopped()) {
    const auto now = std::chrono::steady_clock::now();
    if (now >= deadline) break;
    s.cv.wait_until(lock, std::min(deadline, now + std::chrono::milliseconds(100)));
  }
  const bool got = mine() && !stopped();
  s.queue.erase(std::find(s.queue.begin(), s.queue.end(), ticket));
  if (got) ++s.running;
  lock.unlock();
  s.cv.notify_all();  // the next ticket may be at the front now
  if (got) return Status::Ok();
  if (stopped()) return Status::Unavailable("shutting down: no new trade-off curves");
  return Status::Unavailable(fmt::format(
      "no trade-off slot came free within {:g} s (--tradeoff-concurrency {}); retry later",
      static_cast<double>(wait.count()) / 1000.0, max_concurrent_tradeoffs.load()));
}

void ReleaseTradeoffSlot() {
  TradeoffSlots& s = Slots();
  {
    std::lock_guard lock(s.mu);
    --s.running;
  }
  s.cv.notify_all();
}
}  // namespace

Result<std::shared_ptr<const ModelTradeoff>> Model::Tradeoff(int level, int m_min, int m_max,
                                                             const PvlOverrides& overrides,
                                                             double precision_floor) const {
  if (level < 0 || level >= static_cast<int>(defaults_.size())) {
    return Unexpected(Status::InvalidArgument("level out of range", "level"));
  }
  auto options = Resolve(overrides);
  if (!options) return Unexpected(options.error());
  TradeoffOptions t;
  t.m_min = m_min;
  t.m_max = m_max;
  t.pvl = *options;
  t.precision_floor = precision_floor;
  t.seed = static_cast<std::uint64_t>(doc_.version);
  if (Status s = t.Validate(); !s.ok()) return Unexpected(s);
  // The floor only decides m = auto, so a curve cached for one floor serves every other
  // (re-chosen: ChooseAutoM, ChooseEstimatedM) instead of a new computation of seconds.
  const std::string base = fmt::format("{}|{}|{}|", Key(level, *options), m_min, m_max);
  const std::string key = fmt::format("{}{:a}", base, precision_floor);
  // Single flight: the first request for a key computes it; requests for the same key
  // that arrive meanwhile wait for that computation instead of starting their own.
  std::shared_ptr<TradeoffFlight> flight;
  std::optional<TradeoffAdmission> admission;
  {
    std::lock_guard lock(cache_mu_);
    if (auto it = tradeoff_cache_.find(key); it != tradeoff_cache_.end()) return it->second;
    if (auto it = tradeoff_cache_.lower_bound(base);
        it != tradeoff_cache_.end() && it->first.starts_with(base)) {
      auto curve = std::make_shared<ModelTradeoff>(*it->second);
      ChooseAutoM(precision_floor, &curve->holdout);
      if (perception_) ChooseEstimatedM(precision_floor, curve.get());
      CacheTradeoff(key, curve);
      return std::shared_ptr<const ModelTradeoff>(std::move(curve));
    }
    admission.emplace();
    if (!admission->status().ok()) return Unexpected(admission->status());
    if (auto it = tradeoff_flights_.find(key); it != tradeoff_flights_.end()) {
      flight = it->second;
    } else if (TradeoffsCancelled() || stopping_.load()) {
      return Unexpected(Status::Unavailable("shutting down: no new trade-off curves"));
    } else {
      tradeoff_flights_.emplace(key, std::make_shared<TradeoffFlight>());
    }
  }
  if (flight) {
    std::unique_lock lock(flight->mu);
    flight->cv.wait(lock, [&] { return flight->result.has_value(); });
    return *flight->result;
  }
  // This request owns the flight: it waits for a slot (outside cache_mu_), computes, and
  // hands the result (or the 503) to every request that joined meanwhile.
  Result<std::shared_ptr<const ModelTradeoff>> result =
      Unexpected(Status::Internal("trade-off curve not computed"));
  if (Status slot = AcquireTradeoffSlot(stopping_); !slot.ok()) {
    result = Unexpected(slot);
  } else {
    result = ComputeCurve(level, overrides, t);
    ReleaseTradeoffSlot();
  }
  std::lock_guard lock(cache_mu_);
  if (result) {
    CacheTradeoff(key, *result);
  }
  const auto it = tradeoff_flights_.find(key);
  {
    std::lock_guard flight_lock(it->second->mu);
    it->second->result = result;
  }
  it->second->cv.notify_all();
  tradeoff_flights_.erase(it);
  return result;
}

Result<std::shared_ptr<const ModelTradeoff>> Model::ComputeCurve(int level,
                                                                 const PvlOverrides& overrides,
                                                                 TradeoffOptions t) const {
  t.cancelled = [this] { return TradeoffsCancelled() || stopping_.load(); };
  auto result = ComputeTradeoff(data_, level, t);
  if (!result) return Unexpected(result.error());
  ModelTradeoff curve;
  curve.holdout = std::move(*result);
  if (perception_) {
    const auto start = std::chrono::steady_clock::now();
    curve.estimated = EstimateCurve(level, overrides, curve.holdout);
    curve.estimated_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (t.cancelled()) return Unexpected(Status::Unavailable("trade-off computation cancelled"));
    ChooseEstimatedM(t.precision_floor, &curve);
  } else {
    curve.estimated_message = fmt::format("model version {} has no perception model ({})",
                                          doc_.version, doc_.perception_note);
  }
  return std::make_shared<const ModelTradeoff>(std::move(curve));
}

void Model::CacheTradeoff(const std::string& key,
                          std::shared_ptr<const ModelTradeoff> curve) const {
  if (tradeoff_cache_.size() >= kCacheCapacity) tradeoff_cache_.clear();
  tradeoff_cache_.emplace(key, std::move(curve));
}

void Model::SetMaxConcurrentTradeoffs(int n) {
  max_concurrent_tradeoffs.store(std::clamp(n, 1, 64));
}

int Model::MaxConcurrentTradeoffs() { return max_concurrent_tradeoffs.load(); }

void Model::SetTradeoffWait(std::chrono::milliseconds wait) {
  tradeoff_wait_ms.store(std::clamp<std::int64_t>(wait.count(), 1, 600'000));
}

void Model::CancelTradeoffs(bool cancel) {
  tradeoffs_cancelled.store(cancel);
  Slots().cv.notify_all();  // waiting requests answer 503 now
}

std::size_t Model::CachedTradeoffs() const {
  std::lock_guard lock(cache_mu_);
  return tradeoff_cache_.size();
}

bool Model::TradeoffsCancelled() { return tradeoffs_cancelled.load(); }

void Model::SetWarmUpTradeoffs(bool on) { warm_up_tradeoffs.store(on); }

void Model::StartWarmUp() {
  if (!warm_up_tradeoffs.load()) return;
  warm_up_ = std::thread([this] {
    for (int level = 0; level < static_cast<int>(defaults_.size()); ++level) {
      if (stopping_.load() || TradeoffsCancelled()) return;
      // The curve GET /v1/model/tradeoff?level= computes with no other parameter, which is
      // also the one m = auto reads (m = 1..min(positives, 100)).
      const int m_max = std::clamp(LevelPositives(level), 1, kAutoMMax);
      auto curve = Tradeoff(level, 1, m_max, PvlOverrides{}, kDefaultPrecisionFloor);
      if (!curve && !stopping_.load() && !TradeoffsCancelled()) {
        spdlog::warn("model {}: default trade-off curve of level {} not precomputed: {}",
                     doc_.version, level, curve.error().ToString());
      }
    }
  });
}

Model::~Model() {
  stopping_.store(true);
  if (warm_up_.joinable()) warm_up_.join();
}

int Model::LevelPositives(int level) const {
  int positives = 0;
  for (const ModelFace& f : doc_.faces) positives += f.bin == level ? 1 : 0;
  return positives;
}

Result<int> Model::AutoM(int level, const PvlOverrides& overrides, double precision_floor,
                         AutoMBy by) const {
  if (level < 0 || level >= static_cast<int>(defaults_.size())) {
    return Unexpected(Status::InvalidArgument("level out of range", "level"));
  }
  const int positives = LevelPositives(level);
  PvlOverrides o = overrides;
  o.m.reset();
  o.m_auto = false;
  auto curve = Tradeoff(level, 1, std::clamp(positives, 1, kAutoMMax), o, precision_floor);
  if (!curve) return Unexpected(curve.error());
  const std::optional<int>& m =
      by == AutoMBy::kHoldout ? (*curve)->holdout.auto_m : (*curve)->auto_m_estimated;
  if (!m) {
    if (by == AutoMBy::kEstimated && !perception_) {
      return Unexpected(Status::FailedPrecondition(
          fmt::format("m = auto by estimated precision: {}", (*curve)->estimated_message)));
    }
    return Unexpected(Status::FailedPrecondition(fmt::format(
        "m = auto: no m in 1..{} reaches {} precision {} for level {}",
        std::clamp(positives, 1, kAutoMMax), by == AutoMBy::kHoldout ? "hold-one-out" : "estimated",
        precision_floor, doc_.labels[static_cast<std::size_t>(level)])));
  }
  return *m;
}

}  // namespace smiled::server
