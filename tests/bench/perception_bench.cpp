// Benchmarks of the perception model (DESIGN §11, smiled/perception.h): the fit at 64, 500
// and 2,000 faces, conditioning and leave-one-out at 2,000, and evaluations per second of
// the posterior (mean + sd, mean only, batches) and of the level confidence at 64 and 2,000
// faces. The surveys are synthetic: the 4×4×4 grid plus random faces on [0, 1]^3, a smooth
// rating plus N(0, se²) noise, se in [0.05, 0.4], seeded.
//
//   build/dev/tests/bench/perception_bench --benchmark_repetitions=3
//       --benchmark_report_aggregates_only=true
#include <cmath>
#include <map>
#include <vector>

#include <benchmark/benchmark.h>

#include "smiled/perception.h"
#include "smiled/random.h"

namespace smiled {
namespace {

double Normal(Rng& rng) {
  const double u1 = 1.0 - Uniform01(rng), u2 = Uniform01(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

PerceptionData Survey(int n) {
  Rng rng = MakeRng(2026);
  PerceptionData d;
  d.x.resize(n, 3);
  d.y.resize(n);
  d.se.resize(n);
  for (int i = 0; i < n; ++i) {
    if (i < 64) {
      d.x.row(i) << (i / 16) / 3.0, ((i / 4) % 4) / 3.0, (i % 4) / 3.0;
    } else {
      d.x.row(i) << Uniform01(rng), Uniform01(rng), Uniform01(rng);
    }
    const double x0 = d.x(i, 0), x1 = d.x(i, 1), x2 = d.x(i, 2);
    d.se(i) = UniformReal(rng, 0.05, 0.4);
    d.y(i) = 2.5 + std::sin(4.0 * x0) + 0.8 * std::cos(3.0 * x1) - 2.0 * (x2 - 0.4) * (x2 - 0.4) +
             d.se(i) * Normal(rng);
  }
  return d;
}

// One fitted model per size, shared by the evaluation benchmarks.
const PerceptionModel& Model(int n) {
  static std::map<int, PerceptionModel> cache;
  auto it = cache.find(n);
  if (it == cache.end()) it = cache.emplace(n, *PerceptionModel::Fit(Survey(n))).first;
  return it->second;
}

std::vector<double> Queries() {
  Rng rng = MakeRng(11);
  std::vector<double> q(3 * 4096);
  for (double& v : q) v = Uniform01(rng);
  return q;
}

void BM_Fit(benchmark::State& state) {
  const PerceptionData data = Survey(static_cast<int>(state.range(0)));
  PerceptionFitSummary s;
  for (auto _ : state) {
    auto m = PerceptionModel::Fit(data, {}, &s);
    benchmark::DoNotOptimize(m->log_marginal_likelihood());
  }
  state.counters["fit_faces"] = s.fit_faces;
  state.counters["starts"] = s.starts;
  state.counters["evaluations"] = s.evaluations;
}
BENCHMARK(BM_Fit)->Arg(64)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Fit)->Arg(500)->Arg(2000)->Iterations(1)->Unit(benchmark::kMillisecond);

void BM_Condition(benchmark::State& state) {
  const PerceptionModel& fitted = Model(static_cast<int>(state.range(0)));
  for (auto _ : state) {
    auto m = PerceptionModel::Condition(fitted.data(), fitted.hyperparameters());
    benchmark::DoNotOptimize(m->alpha().data());
  }
}
BENCHMARK(BM_Condition)->Arg(64)->Arg(2000)->Unit(benchmark::kMillisecond);

void BM_LeaveOneOut(benchmark::State& state) {
  const PerceptionModel& m = Model(static_cast<int>(state.range(0)));
  for (auto _ : state) {
    const Result<LooDiagnostics> loo = m.LeaveOneOut();
    benchmark::DoNotOptimize(loo->rmse);
  }
}
BENCHMARK(BM_LeaveOneOut)->Arg(64)->Arg(2000)->Unit(benchmark::kMillisecond);

void BM_Predict(benchmark::State& state) {
  const PerceptionModel& m = Model(static_cast<int>(state.range(0)));
  const std::vector<double> q = Queries();
  std::size_t i = 0;
  double sum = 0.0;
  for (auto _ : state) sum += m.Predict(q.data() + 3 * (i++ & 4095)).sd;
  benchmark::DoNotOptimize(sum);
  state.counters["evaluations_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Predict)->Arg(64)->Arg(2000);

void BM_PredictMean(benchmark::State& state) {
  const PerceptionModel& m = Model(static_cast<int>(state.range(0)));
  const std::vector<double> q = Queries();
  std::size_t i = 0;
  double sum = 0.0;
  for (auto _ : state) sum += m.PredictMean(q.data() + 3 * (i++ & 4095));
  benchmark::DoNotOptimize(sum);
  state.counters["evaluations_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_PredictMean)->Arg(64)->Arg(2000);

// 1,000 points per call (the POST /v1/predict batch).
void BM_PredictBatch(benchmark::State& state) {
  const PerceptionModel& m = Model(static_cast<int>(state.range(0)));
  const std::vector<double> q = Queries();
  Eigen::MatrixXd points(1000, 3);
  for (Eigen::Index i = 0; i < 1000; ++i)
    for (Eigen::Index c = 0; c < 3; ++c) points(i, c) = q[static_cast<size_t>(3 * i + c)];
  Eigen::VectorXd mean, sd;
  for (auto _ : state) {
    m.PredictBatch(points, &mean, &sd);
    benchmark::DoNotOptimize(sd.data());
  }
  state.counters["evaluations_per_s"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * 1000.0, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_PredictBatch)->Arg(64)->Arg(2000)->Unit(benchmark::kMillisecond);

// confidence(x, level) for one level per point: Predict, then LevelConfidence (4 levels,
// boundaries at the quartiles of the face means' range).
void BM_Confidence(benchmark::State& state) {
  const PerceptionModel& m = Model(static_cast<int>(state.range(0)));
  const double lo = m.data().y.minCoeff(), hi = m.data().y.maxCoeff();
  const std::vector<double> b = {lo + 0.25 * (hi - lo), lo + 0.5 * (hi - lo),
                                 lo + 0.75 * (hi - lo)};
  const std::vector<double> q = Queries();
  std::size_t i = 0;
  double sum = 0.0;
  for (auto _ : state) {
    const PerceptionPrediction p = m.Predict(q.data() + 3 * (i & 4095));
    sum += LevelConfidence(p, b, static_cast<int>(i & 3));
    ++i;
  }
  benchmark::DoNotOptimize(sum);
  state.counters["evaluations_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Confidence)->Arg(64)->Arg(2000);

// LevelConfidence alone, from a given posterior (the Φ differences).
void BM_LevelConfidenceOnly(benchmark::State& state) {
  const std::vector<double> b = {1.5, 2.5, 3.5};
  std::size_t i = 0;
  double sum = 0.0;
  for (auto _ : state) {
    const PerceptionPrediction p{1.0 + 0.001 * static_cast<double>(i & 4095), 0.2};
    sum += LevelConfidence(p, b, static_cast<int>(i & 3));
    ++i;
  }
  benchmark::DoNotOptimize(sum);
  state.counters["evaluations_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_LevelConfidenceOnly);

}  // namespace
}  // namespace smiled

BENCHMARK_MAIN();
