// server/metrics/metrics.h — a small Prometheus registry (text exposition format 0.0.4).
//
// Counters, gauges and histograms, each identified by a metric name plus a set of labels.
// Components ask the registry for a metric once and keep the reference (it stays valid
// for the registry's lifetime); updating a metric is lock-free (counters, gauges) or takes
// a per-histogram mutex, so hot paths pay almost nothing:
//
//   auto& accepted = metrics->GetCounter("smiled_ingest_responses_total",
//                                        "Survey responses stored", {{"result", "accepted"}});
//   accepted.Inc(n);
//   metrics->GetGauge("smiled_model_version", "Published model version").Set(7);
//   metrics->GetHistogram("smiled_retrain_duration_seconds", "Retrain wall time",
//                         {}, Metrics::ExponentialBuckets(0.01, 2, 12)).Observe(secs);
//   metrics->SetGaugeCallback("smiled_rigs_cached", "Rigs in the cache", {},
//                             [&cache] { return double(cache.size()); });
//
// The HTTP edge records smiled_http_requests_total{route,method,status} and
// smiled_http_request_duration_seconds{route,method} itself, with bounded label values
// (server/http/access_log.h). Label values are escaped (backslash, quote, newline) and
// invalid UTF-8 in them becomes U+FFFD, so the exposition is always valid UTF-8.
//
// Names must match [a-zA-Z_:][a-zA-Z0-9_:]*, label names [a-zA-Z_][a-zA-Z0-9_]* (not
// starting "__", not "le" on histograms); invalid characters are replaced by '_' and
// logged (a programmer error, not a runtime failure). Asking for an existing name with
// another type logs an error and returns a detached metric that is never exported.
//
// Thread-safety: every member function may be called concurrently. Gauge callbacks run
// while Render() holds the registry lock: they must be fast and must not call into the
// registry.
#ifndef SMILED_SERVER_METRICS_METRICS_H_
#define SMILED_SERVER_METRICS_METRICS_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "server/http/http.h"

namespace smiled::server {

using Labels = std::vector<std::pair<std::string, std::string>>;

// Monotonic counter. Inc() with a negative or NaN value is ignored.
class Counter {
 public:
  void Inc(double v = 1.0);
  double Value() const { return value_.load(std::memory_order_relaxed); }

 private:
  std::atomic<double> value_{0.0};
};

class Gauge {
 public:
  void Set(double v) { value_.store(v, std::memory_order_relaxed); }
  void Inc(double v = 1.0) { value_.fetch_add(v, std::memory_order_relaxed); }
  void Dec(double v = 1.0) { value_.fetch_sub(v, std::memory_order_relaxed); }
  double Value() const { return value_.load(std::memory_order_relaxed); }

 private:
  std::atomic<double> value_{0.0};
};

// Cumulative histogram with fixed upper bounds (an implicit +Inf bucket is added).
class Histogram {
 public:
  // `bounds` sorted ascending, finite; duplicates removed.
  explicit Histogram(std::vector<double> bounds);
  void Observe(double v);  // NaN is ignored

  struct Snapshot {
    std::vector<double> bounds;             // upper bounds, without +Inf
    std::vector<std::uint64_t> cumulative;  // bounds.size() + 1 entries, last = count
    double sum = 0.0;
    std::uint64_t count = 0;
  };
  Snapshot Snap() const;

 private:
  std::vector<double> bounds_;
  mutable std::mutex mu_;
  std::vector<std::uint64_t> counts_;  // GUARDED_BY(mu_), per bucket (not cumulative)
  double sum_ = 0.0;                   // GUARDED_BY(mu_)
};

class Metrics {
 public:
  Metrics() = default;
  Metrics(const Metrics&) = delete;
  Metrics& operator=(const Metrics&) = delete;

  // Returns the metric `name{labels}`, creating it (and its family, with `help`) on first
  // use. Label order does not matter. The reference is valid as long as the registry.
  Counter& GetCounter(std::string_view name, std::string_view help, const Labels& labels = {});
  Gauge& GetGauge(std::string_view name, std::string_view help, const Labels& labels = {});
  // `buckets` is used when the family is created (first call); later calls reuse it.
  Histogram& GetHistogram(std::string_view name, std::string_view help, const Labels& labels = {},
                          std::vector<double> buckets = DefaultLatencyBuckets());
  // A gauge whose value is read from `fn` at every Render() (e.g. a cache size).
  // Replaces an earlier callback of the same name and labels.
  void SetGaugeCallback(std::string_view name, std::string_view help, const Labels& labels,
                        std::function<double()> fn);

  // The whole registry in Prometheus text format 0.0.4, families sorted by name.
  std::string Render() const;

  // 5 ms … 10 s, for request latencies in seconds.
  static std::vector<double> DefaultLatencyBuckets();
  // start, start·factor, … (count bounds).
  static std::vector<double> ExponentialBuckets(double start, double factor, int count);

 private:
  enum class Type { kCounter, kGauge, kHistogram };
  struct Child {
    Labels labels;  // sorted by name
    std::unique_ptr<Counter> counter;
    std::unique_ptr<Gauge> gauge;
    std::unique_ptr<Histogram> histogram;
    std::function<double()> callback;
  };
  struct Family {
    Type type;
    std::string help;
    std::vector<double> buckets;
    std::map<std::string, Child> children;  // key: rendered label set
  };
  Child* FindOrCreate(Type type, std::string_view name, std::string_view help, const Labels& labels,
                      std::vector<double>* buckets);

  mutable std::mutex mu_;
  std::map<std::string, Family> families_;  // GUARDED_BY(mu_)
  // Metrics handed out on a type clash; kept alive, never rendered. GUARDED_BY(mu_)
  std::vector<std::unique_ptr<Child>> detached_;
};

// The Content-Type of the text exposition format.
inline constexpr std::string_view kMetricsContentType = "text/plain; version=0.0.4; charset=utf-8";

// A 200 response with metrics.Render() (for the GET /metrics route).
HttpResponse MetricsResponse(const Metrics& metrics);

// Formats a sample value the way Prometheus expects ("+Inf", "-Inf", "NaN", shortest
// round-trip decimal otherwise).
std::string FormatMetricValue(double v);

}  // namespace smiled::server

#endif  // SMILED_SERVER_METRICS_METRICS_H_
