// server/metrics/metrics.cpp — Prometheus registry (see metrics.h).
#include "server/metrics/metrics.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "server/http/utf8_text.h"

namespace smiled::server {
namespace {

bool ValidName(std::string_view s, bool allow_colon) {
  if (s.empty()) return false;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    const bool ok =
        std::isalpha(c) || c == '_' || (allow_colon && c == ':') || (i > 0 && std::isdigit(c));
    if (!ok) return false;
  }
  return true;
}

std::string Sanitize(std::string_view s, bool allow_colon) {
  std::string out(s);
  if (out.empty()) out = "_";
  for (std::size_t i = 0; i < out.size(); ++i) {
    const auto c = static_cast<unsigned char>(out[i]);
    const bool ok =
        std::isalpha(c) || c == '_' || (allow_colon && c == ':') || (i > 0 && std::isdigit(c));
    if (!ok) out[i] = '_';
  }
  return out;
}

// Prometheus text-format escaping: backslash and newline always (HELP text), and the
// double quote too inside label values.
std::string Escape(std::string_view s, bool quote) {
  std::string out;
  out.reserve(s.size());
  for (char c : s) {
    if (c == '\\') {
      out += "\\\\";
    } else if (c == '\n') {
      out += "\\n";
    } else if (quote && c == '"') {
      out += "\\\"";
    } else {
      out += c;
    }
  }
  return out;
}

// Invalid UTF-8 becomes U+FFFD first: the exposition format is UTF-8 (a scraper rejects
// the whole page otherwise).
std::string EscapeHelp(std::string_view s) { return Escape(ToValidUtf8(s), /*quote=*/false); }
std::string EscapeLabelValue(std::string_view s) { return Escape(ToValidUtf8(s), /*quote=*/true); }

// `{a="1",b="2"}` (empty string for no labels); `extra` is appended (histogram `le`).
std::string RenderLabels(const Labels& labels, std::string_view extra_name = {},
                         std::string_view extra_value = {}) {
  if (labels.empty() && extra_name.empty()) return {};
  std::string out = "{";
  bool first = true;
  for (const auto& [k, v] : labels) {
    if (!first) out += ',';
    first = false;
    out += k;
    out += "=\"";
    out += EscapeLabelValue(v);
    out += '"';
  }
  if (!extra_name.empty()) {
    if (!first) out += ',';
    out += extra_name;
    out += "=\"";
    out += extra_value;
    out += '"';
  }
  out += '}';
  return out;
}

std::string_view TypeName(int t) {
  switch (t) {
    case 0:
      return "counter";
    case 1:
      return "gauge";
    default:
      return "histogram";
  }
}

}  // namespace

std::string FormatMetricValue(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "+Inf" : "-Inf";
  return fmt::format("{}", v);
}

void Counter::Inc(double v) {
  if (!(v >= 0.0)) return;  // negative or NaN
  value_.fetch_add(v, std::memory_order_relaxed);
}

Histogram::Histogram(std::vector<double> bounds) {
  bounds.erase(
      std::remove_if(bounds.begin(), bounds.end(), [](double b) { return !std::isfinite(b); }),
      bounds.end());
  std::sort(bounds.begin(), bounds.end());
  bounds.erase(std::unique(bounds.begin(), bounds.end()), bounds.end());
  bounds_ = std::move(bounds);
  counts_.assign(bounds_.size() + 1, 0);
}

void Histogram::Observe(double v) {
  if (std::isnan(v)) return;
  // First bucket whose upper bound is >= v (Prometheus buckets are "le").
  const auto it = std::lower_bound(bounds_.begin(), bounds_.end(), v);
  const auto idx = static_cast<std::size_t>(it - bounds_.begin());
  std::lock_guard<std::mutex> lock(mu_);
  ++counts_[idx];
  sum_ += v;
}

Histogram::Snapshot Histogram::Snap() const {
  Snapshot s;
  s.bounds = bounds_;
  std::lock_guard<std::mutex> lock(mu_);
  s.cumulative.resize(counts_.size());
  std::uint64_t acc = 0;
  for (std::size_t i = 0; i < counts_.size(); ++i) {
    acc += counts_[i];
    s.cumulative[i] = acc;
  }
  s.count = acc;
  s.sum = sum_;
  return s;
}

std::vector<double> Metrics::DefaultLatencyBuckets() {
  return {0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10};
}

std::vector<double> Metrics::ExponentialBuckets(double start, double factor, int count) {
  std::vector<double> out;
  double b = start;
  for (int i = 0; i < count; ++i) {
    out.push_back(b);
    b *= factor;
  }
  return out;
}

Metrics::Child* Metrics::FindOrCreate(Type type, std::string_view name, std::string_view help,
                                      const Labels& labels, std::vector<double>* buckets) {
  std::string fname(name);
  if (!ValidName(name, true)) {
    fname = Sanitize(name, true);
    spdlog::error("metrics: invalid metric name '{}', using '{}'", name, fname);
  }
  Labels sorted;
  sorted.reserve(labels.size());
  for (const auto& [k, v] : labels) {
    std::string key = k;
    const bool reserved = key.rfind("__", 0) == 0 || (type == Type::kHistogram && key == "le");
    if (!ValidName(key, false) || reserved) {
      key = reserved ? "x" + Sanitize(key, false) : Sanitize(key, false);
      spdlog::error("metrics: invalid label name '{}' on {}, using '{}'", k, fname, key);
    }
    sorted.emplace_back(std::move(key), v);
  }
  std::sort(sorted.begin(), sorted.end());
  const std::string key = RenderLabels(sorted);

  std::lock_guard<std::mutex> lock(mu_);
  auto fit = families_.find(fname);
  if (fit == families_.end()) {
    Family fam{type, std::string(help), {}, {}};
    if (type == Type::kHistogram) fam.buckets = buckets ? *buckets : DefaultLatencyBuckets();
    fit = families_.emplace(fname, std::move(fam)).first;
  }
  Family& fam = fit->second;
  if (fam.type != type) {
    spdlog::error("metrics: '{}' is a {}, not a {}; the update is not exported", fname,
                  TypeName(static_cast<int>(fam.type)), TypeName(static_cast<int>(type)));
    auto child = std::make_unique<Child>();
    child->counter = std::make_unique<Counter>();
    child->gauge = std::make_unique<Gauge>();
    child->histogram = std::make_unique<Histogram>(buckets ? *buckets : DefaultLatencyBuckets());
    detached_.push_back(std::move(child));
    return detached_.back().get();
  }
  auto cit = fam.children.find(key);
  if (cit == fam.children.end()) {
    Child child;
    child.labels = std::move(sorted);
    switch (type) {
      case Type::kCounter:
        child.counter = std::make_unique<Counter>();
        break;
      case Type::kGauge:
        child.gauge = std::make_unique<Gauge>();
        break;
      case Type::kHistogram:
        child.histogram = std::make_unique<Histogram>(fam.buckets);
        break;
    }
    cit = fam.children.emplace(key, std::move(child)).first;
  }
  return &cit->second;
}

Counter& Metrics::GetCounter(std::string_view name, std::string_view help, const Labels& labels) {
  return *FindOrCreate(Type::kCounter, name, help, labels, nullptr)->counter;
}

Gauge& Metrics::GetGauge(std::string_view name, std::string_view help, const Labels& labels) {
  return *FindOrCreate(Type::kGauge, name, help, labels, nullptr)->gauge;
}

Histogram& Metrics::GetHistogram(std::string_view name, std::string_view help, const Labels& labels,
                                 std::vector<double> buckets) {
  return *FindOrCreate(Type::kHistogram, name, help, labels, &buckets)->histogram;
}

void Metrics::SetGaugeCallback(std::string_view name, std::string_view help, const Labels& labels,
                               std::function<double()> fn) {
  Child* c = FindOrCreate(Type::kGauge, name, help, labels, nullptr);
  std::lock_guard<std::mutex> lock(mu_);
  c->callback = std::move(fn);
}

std::string Metrics::Render() const {
  std::string out;
  std::lock_guard<std::mutex> lock(mu_);
  for (const auto& [name, fam] : families_) {
    out += "# HELP " + name + " " + EscapeHelp(fam.help) + "\n";
    out += "# TYPE " + name + " " + std::string(TypeName(static_cast<int>(fam.type))) + "\n";
    for (const auto& [key, child] : fam.children) {
      switch (fam.type) {
        case Type::kCounter:
          out += name + key + " " + FormatMetricValue(child.counter->Value()) + "\n";
          break;
        case Type::kGauge: {
          double v = child.gauge->Value();
          if (child.callback) {
            try {
              v = child.callback();
            } catch (...) {
              v = std::numeric_limits<double>::quiet_NaN();
            }
          }
          out += name + key + " " + FormatMetricValue(v) + "\n";
          break;
        }
        case Type::kHistogram: {
          const Histogram::Snapshot s = child.histogram->Snap();
          for (std::size_t i = 0; i < s.cumulative.size(); ++i) {
            const std::string le = i < s.bounds.size() ? FormatMetricValue(s.bounds[i]) : "+Inf";
            out += name + "_bucket" + RenderLabels(child.labels, "le", le) + " " +
                   std::to_string(s.cumulative[i]) + "\n";
          }
          out += name + "_sum" + key + " " + FormatMetricValue(s.sum) + "\n";
          out += name + "_count" + key + " " + std::to_string(s.count) + "\n";
          break;
        }
      }
    }
  }
  return out;
}

HttpResponse MetricsResponse(const Metrics& metrics) {
  return HttpResponse::Text(200, std::string(kMetricsContentType), metrics.Render());
}

}  // namespace smiled::server
