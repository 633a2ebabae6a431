// The trade-off section of server/model/model.h: single flight per curve, the bound on
// distinct computations, cancellation at shutdown, and the default curves computed in the
// background when a model is published (issue 19 §3).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <catch2/catch.hpp>

#include "server/model/model.h"
#include "server/model/train_model.h"

using namespace smiled;
using namespace smiled::server;

namespace {

// The default 4×4×4 sweep, rated by the synthetic rating of tests/core/sweep_fixture.h.
storage::TrainingSnapshot SweepSnapshot() {
  storage::TrainingSnapshot s;
  const double angle[] = {-8, 0, 8, 16}, ext[] = {0.34, 0.40, 0.46, 0.52},
               dental[] = {0.0, 0.08, 0.16, 0.24};
  int i = 0;
  for (double a : angle)
    for (double e : ext)
      for (double d : dental) {
        storage::FaceWithAggregate f;
        f.face.id = "t" + std::to_string(100 + i++);
        f.face.features = {a, e, d};
        f.aggregate.n = 30;
        f.aggregate.mean = 2.0 + 0.11 * a + 7.3 * (e - 0.34) - 31.0 * (d - 0.13) * (d - 0.13);
        f.aggregate.m2 = 0.25 * 29;
        s.faces.push_back(f);
        s.responses += 30;
      }
  s.fingerprint = "tradeoff";
  return s;
}

std::shared_ptr<const Model> Train() {
  const ModelVersion v = TrainModel(SweepSnapshot(), {}, {1, "2026-12-19T00:00:00Z", "fp"});
  REQUIRE(v.outcome == TrainOutcome::kPublished);
  return v.model;
}

// Runs request(i) on `threads` threads released at once; returns each thread's result.
std::vector<Result<std::shared_ptr<const ModelTradeoff>>> Together(
    int threads, const std::function<Result<std::shared_ptr<const ModelTradeoff>>(int)>& request) {
  std::vector<Result<std::shared_ptr<const ModelTradeoff>>> got(
      static_cast<std::size_t>(threads), Unexpected(Status::Internal("not run")));
  std::atomic<int> ready{0};
  std::vector<std::thread> pool;
  for (int i = 0; i < threads; ++i) {
    pool.emplace_back([&, i] {
      ready.fetch_add(1);
      while (ready.load() < threads) std::this_thread::yield();
      got[static_cast<std::size_t>(i)] = request(i);
    });
  }
  for (std::thread& t : pool) t.join();
  return got;
}

// A flood of requests with one slot: at least the 3 admitted are served (sharing one
// computation when `shared`), and at least one is refused with 503 whose message has `why`.
void CheckFlood(const std::vector<Result<std::shared_ptr<const ModelTradeoff>>>& results,
                const std::string& why, bool shared) {
  int served = 0, refused = 0;
  const ModelTradeoff* first = nullptr;
  for (const auto& got : results) {
    if (got) {
      ++served;
      if (!first) first = got->get();
      if (shared) CHECK(got->get() == first);
      continue;
    }
    ++refused;
    CHECK(got.error().code() == StatusCode::kUnavailable);
    CHECK(got.error().message().find(why) != std::string::npos);
  }
  CHECK(served >= 3);
  CHECK(refused >= 1);
}

}  // namespace

TEST_CASE("model_tradeoff: concurrent requests for one curve share one computation",
          "[model_tradeoff]") {
  Model::SetMaxConcurrentTradeoffs(1);
  const auto model = Train();
  constexpr int kThreads = 3;  // the requests one slot admits past the cache
  const auto got = Together(kThreads, [&](int) { return model->Tradeoff(3, 1, 16, {}, 0.9); });
  for (int i = 0; i < kThreads; ++i) {
    INFO("thread " << i);
    REQUIRE(got[static_cast<std::size_t>(i)].has_value());  // no 503 for the same curve
    CHECK(got[static_cast<std::size_t>(i)]->get() == got[0]->get());
  }
  CHECK(got[0].value()->holdout.curve.size() == 16);
}

TEST_CASE("model_tradeoff: another precision floor re-chooses m = auto of the cached curve",
          "[model_tradeoff]") {
  const auto model = Train();
  const auto fresh = Train();  // an independent model: the oracle of each floor
  const auto first = model->Tradeoff(3, 1, 16, {}, 0.9);
  REQUIRE(first);
  for (const double floor : {0.5, 0.7, 0.95, 0.9}) {
    INFO("floor " << floor);
    const auto got = model->Tradeoff(3, 1, 16, {}, floor);
    const auto want = fresh->Tradeoff(3, 1, 16, {}, floor);
    REQUIRE(got);
    REQUIRE(want);
    // Not computed again: the same timing as the first computation.
    CHECK((*got)->holdout.seconds == (*first)->holdout.seconds);
    CHECK((*got)->holdout.auto_m == (*want)->holdout.auto_m);
    CHECK((*got)->holdout.message == (*want)->holdout.message);
    CHECK((*got)->auto_m_estimated == (*want)->auto_m_estimated);
    CHECK((*got)->estimated_message == (*want)->estimated_message);
    REQUIRE((*got)->holdout.curve.size() == (*want)->holdout.curve.size());
    for (std::size_t i = 0; i < (*got)->holdout.curve.size(); ++i) {
      const double a = (*got)->holdout.curve[i].precision, b = (*want)->holdout.curve[i].precision;
      CHECK(((std::isnan(a) && std::isnan(b)) || a == b));
    }
  }
  CHECK(model->Tradeoff(3, 1, 16, {}, 0.9)->get() == first->get());  // the cached one itself
}

TEST_CASE("model_tradeoff: distinct curves beyond the slots wait for one, a flood gets 503",
          "[model_tradeoff]") {
  Model::SetMaxConcurrentTradeoffs(1);
  // Long enough that every waiter is served however slow this machine (or ASan) is: the
  // admission logic is checked here, the timeout in the next case.
  Model::SetTradeoffWait(std::chrono::minutes(10));
  const auto model = Train();
  // `threads` distinct curves (m ranges) requested at once with one slot.
  const auto run = [&](int threads, int m_max) {
    return Together(threads, [&](int i) { return model->Tradeoff(3, 1, m_max + i, {}, 0.9); });
  };
  // One computes, two wait: all three curves are served.
  for (const auto& got : run(3, 200)) {
    REQUIRE(got.has_value());
    CHECK((*got)->holdout.curve.size() >= 200);
  }
  // Eight at once: one computes, two wait, and the others answer 503 at once, saying why.
  CheckFlood(run(8, 300), "retry later", false);
  // Eight at once for one curve: the joiners count too (else a flood of one public curve
  // holds every HTTP worker); the served ones share one computation.
  CheckFlood(Together(8, [&](int) { return model->Tradeoff(2, 1, 400, {}, 0.9); }), "busy", true);
  Model::SetTradeoffWait(std::chrono::seconds(15));
}

TEST_CASE("model_tradeoff: a request that waits past the limit gets 503 saying so",
          "[model_tradeoff]") {
  Model::SetMaxConcurrentTradeoffs(1);
  Model::SetTradeoffWait(std::chrono::milliseconds(1));
  const auto model = Train();
  // Two distinct curves at once, one slot, 1 ms of patience: unless the first curve
  // finished within the 1 ms (it takes tens of ms at least), the other is refused.
  const auto got = Together(2, [&](int i) { return model->Tradeoff(1, 1, 400 + i, {}, 0.9); });
  Model::SetTradeoffWait(std::chrono::seconds(15));
  int served = 0;
  for (const auto& r : got) {
    if (r) {
      ++served;
      continue;
    }
    CHECK(r.error().code() == StatusCode::kUnavailable);
    CHECK(r.error().message().find("no trade-off slot came free within 0.001 s") !=
          std::string::npos);
  }
  CHECK(served == 1);
}

TEST_CASE("model_tradeoff: a shutdown cancels a running curve and refuses new ones",
          "[model_tradeoff]") {
  const auto model = Train();
  Result<std::shared_ptr<const ModelTradeoff>> running = Unexpected(Status::Internal("not run"));
  std::thread worker([&] { running = model->Tradeoff(0, 1, 16, {}, 0.5); });
  std::this_thread::sleep_for(std::chrono::milliseconds(5));
  Model::CancelTradeoffs(true);
  worker.join();
  const auto refused = model->Tradeoff(1, 1, 16, {}, 0.5);
  Model::CancelTradeoffs(false);
  REQUIRE_FALSE(running.has_value());
  CHECK(running.error().code() == StatusCode::kUnavailable);
  REQUIRE_FALSE(refused.has_value());
  CHECK(refused.error().code() == StatusCode::kUnavailable);
  // Nothing cancelled was cached: the same curve computes in full afterwards.
  const auto again = model->Tradeoff(0, 1, 16, {}, 0.5);
  REQUIRE(again.has_value());
  CHECK((*again)->holdout.curve.size() == 16);
}

TEST_CASE("model_tradeoff: a published model computes its default curves in the background",
          "[model_tradeoff]") {
  Model::SetWarmUpTradeoffs(true);
  const auto model = Train();
  Model::SetWarmUpTradeoffs(false);
  const int levels = static_cast<int>(model->labels().size());
  // Bounded wait: the four 64-face curves take well under a second.
  for (int i = 0; i < 3000 && model->CachedTradeoffs() < static_cast<std::size_t>(levels); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  REQUIRE(model->CachedTradeoffs() == static_cast<std::size_t>(levels));
  for (int level = 0; level < levels; ++level) {
    int positives = 0;
    for (const ModelFace& f : model->document().faces) positives += f.bin == level ? 1 : 0;
    // The curve a GET /v1/model/tradeoff?level= with no other parameter asks for.
    const auto curve = model->Tradeoff(level, 1, std::clamp(positives, 1, 100), {}, 0.9);
    REQUIRE(curve.has_value());
  }
  CHECK(model->CachedTradeoffs() == static_cast<std::size_t>(levels));  // all were hits
  // Destroying a model while it warms up stops the warm-up (the destructor joins it).
  Model::SetWarmUpTradeoffs(true);
  auto busy = Train();
  Model::SetWarmUpTradeoffs(false);
  busy.reset();
}
