// Benchmarks of server/storage (issue 6): ingest throughput through group commit, and the
// trainer's snapshot read as the number of stored responses grows.
//
//   storage_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//
// BM_Ingest/<batch>/<submitters>/<sync>: `submitters` threads each submit 20 batches of
// `batch` responses per iteration and wait for each acknowledgement (after COMMIT);
// sync 0 = FULL, 1 = NORMAL. items_per_second = responses acknowledged per second.
// BM_Snapshot/<responses>: ReadTrainingSnapshot() on a database holding that many
// responses over the 64 faces of the default sweep.
// BM_OpenQuickCheck/<responses>: Store::Open (identity check + PRAGMA quick_check) of it.
// BM_SurveyNextFor/<faces>: the store call of one GET /v1/survey/next?count=5 under the sweep
// (Store::SurveyNextFor) for a participant who has rated a quarter of `faces` faces, each
// face rated 1..20 times by others, with the tablet's 5 faces of its last answer offered
// first and 7 other tablets' 5 faces each excluded.
// Databases live in a temporary directory under /tmp, removed at exit.
#include <stdlib.h>

#include <atomic>
#include <filesystem>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include "server/simulate/simulate.h"
#include "server/storage/store.h"

namespace {

namespace fs = std::filesystem;
using namespace smiled::server;

class BenchDir {
 public:
  BenchDir() {
    std::string tmpl = "/tmp/smiled-storage-bench-XXXXXX";
    if (mkdtemp(tmpl.data()) == nullptr) std::abort();
    path_ = tmpl;
  }
  ~BenchDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  std::string File(const std::string& name) const { return (path_ / name).string(); }

 private:
  fs::path path_;
};

BenchDir& Dir() {
  static BenchDir dir;
  return dir;
}

std::unique_ptr<storage::Store> OpenOrDie(const std::string& path, storage::Synchronous sync) {
  storage::StoreOptions o;
  o.path = path;
  o.synchronous = sync;
  auto s = storage::Store::Open(o);
  if (!s) {
    fmt::print(stderr, "open failed: {}\n", s.error().ToString());
    std::abort();
  }
  return std::move(*s);
}

storage::Response MakeResponse(std::uint64_t n, int face) {
  storage::Response r;
  r.id = fmt::format("00000000-0000-4000-8000-{:012x}", n);
  r.face_id = fmt::format("f{:03}", face);
  r.participant_id = fmt::format("bench-p{}", n / 10);
  r.quality = static_cast<std::int64_t>(1 + n % 7);
  r.intent = "happy";
  r.created_at = "2026-12-12T10:15:00Z";
  return r;
}

std::atomic<std::uint64_t> g_next_id{0};

void BM_Ingest(benchmark::State& state) {
  const auto batch = static_cast<int>(state.range(0));
  const auto submitters = static_cast<int>(state.range(1));
  const auto sync =
      state.range(2) == 0 ? storage::Synchronous::kFull : storage::Synchronous::kNormal;
  constexpr int kBatchesPerSubmitter = 20;
  const std::string path = Dir().File(
      fmt::format("ingest-{}-{}-{}-{}.db", batch, submitters, state.range(2), g_next_id.load()));
  auto store = OpenOrDie(path, sync);
  if (!store->UpsertFaces(simulate::DefaultStimulusSweep())) std::abort();
  std::int64_t total = 0;
  for (auto _ : state) {
    std::vector<std::thread> threads;
    std::atomic<std::int64_t> acked{0};
    for (int t = 0; t < submitters; ++t) {
      threads.emplace_back([&] {
        for (int b = 0; b < kBatchesPerSubmitter; ++b) {
          std::vector<storage::Response> rs;
          rs.reserve(static_cast<std::size_t>(batch));
          for (int i = 0; i < batch; ++i) {
            const std::uint64_t n = g_next_id++;
            rs.push_back(MakeResponse(n, static_cast<int>(n % 64)));
          }
          auto r = store->InsertResponses(std::move(rs));
          if (!r) std::abort();
          acked += r->accepted;
        }
      });
    }
    for (auto& th : threads) th.join();
    total += acked.load();
  }
  state.SetItemsProcessed(total);
  const auto stats = store->writer_stats();
  state.counters["jobs_per_txn"] =
      static_cast<double>(stats.jobs_submitted) / static_cast<double>(stats.transactions);
  store->Close();
  store.reset();
  std::error_code ec;
  for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(path + suffix, ec);
}
BENCHMARK(BM_Ingest)
    ->ArgNames({"batch", "submitters", "normal"})
    ->ArgsProduct({{1, 100}, {1, 8}, {0, 1}})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond)
    ->MinTime(0.3);

// A database with `n` responses over the 64 sweep faces, built once per n.
const std::string& PreparedDatabase(std::int64_t n) {
  static std::map<std::int64_t, std::string> paths;
  auto it = paths.find(n);
  if (it != paths.end()) return it->second;
  const std::string path = Dir().File(fmt::format("snapshot-{}.db", n));
  {
    auto store = OpenOrDie(path, storage::Synchronous::kNormal);
    if (!store->UpsertFaces(simulate::DefaultStimulusSweep())) std::abort();
    constexpr std::int64_t kChunk = 20000;
    for (std::int64_t at = 0; at < n; at += kChunk) {
      std::vector<storage::Response> rs;
      for (std::int64_t i = at; i < std::min(n, at + kChunk); ++i) {
        rs.push_back(MakeResponse(static_cast<std::uint64_t>(i), static_cast<int>(i % 64)));
      }
      if (!store->InsertResponses(std::move(rs))) std::abort();
    }
  }
  return paths.emplace(n, path).first->second;
}

void BM_Snapshot(benchmark::State& state) {
  const std::string& path = PreparedDatabase(state.range(0));
  auto store = OpenOrDie(path, storage::Synchronous::kFull);
  for (auto _ : state) {
    auto snap = store->ReadTrainingSnapshot();
    if (!snap || snap->responses != state.range(0)) std::abort();
    benchmark::DoNotOptimize(snap->faces.data());
  }
}
BENCHMARK(BM_Snapshot)
    ->ArgName("responses")
    ->Arg(10000)
    ->Arg(1000000)
    ->Unit(benchmark::kMicrosecond);

void BM_OpenQuickCheck(benchmark::State& state) {
  const std::string& path = PreparedDatabase(state.range(0));
  for (auto _ : state) {
    auto store = OpenOrDie(path, storage::Synchronous::kFull);
    benchmark::DoNotOptimize(store.get());
  }
}
BENCHMARK(BM_OpenQuickCheck)
    ->ArgName("responses")
    ->Arg(10000)
    ->Arg(1000000)
    ->Unit(benchmark::kMillisecond);

// A database of `faces` faces: the participant "bench-survey" has rated every fourth one, and
// face i has 1 + i % 20 ratings of other participants. Built once per size.
const std::string& SurveyDatabase(int faces) {
  static std::map<int, std::string> paths;
  auto it = paths.find(faces);
  if (it != paths.end()) return it->second;
  const std::string path = Dir().File(fmt::format("survey-{}.db", faces));
  {
    auto store = OpenOrDie(path, storage::Synchronous::kNormal);
    std::vector<storage::Face> fs;
    for (int i = 0; i < faces; ++i) {
      storage::Face f;
      f.id = fmt::format("s{:05}", i);
      f.label = "bench";
      f.features << 0.01 * (i % 100), 0.1 + 0.001 * (i / 100), 0.0;
      fs.push_back(std::move(f));
    }
    if (!store->UpsertFaces(fs)) std::abort();
    std::vector<storage::Response> rs;
    std::uint64_t n = 0;
    for (int i = 0; i < faces; ++i) {
      for (int k = 0; k < 1 + i % 20; ++k) {
        storage::Response r = MakeResponse(n++, 0);
        r.face_id = fs[static_cast<std::size_t>(i)].id;
        r.participant_id = fmt::format("other-{}", k);
        rs.push_back(std::move(r));
      }
      if (i % 4 == 0) {
        storage::Response r = MakeResponse(n++, 0);
        r.face_id = fs[static_cast<std::size_t>(i)].id;
        r.participant_id = "bench-survey";
        rs.push_back(std::move(r));
      }
    }
    if (!store->InsertResponses(std::move(rs))) std::abort();
  }
  return paths.emplace(faces, path).first->second;
}

void BM_SurveyNextFor(benchmark::State& state) {
  const int faces = static_cast<int>(state.range(0));
  auto store = OpenOrDie(SurveyDatabase(faces), storage::Synchronous::kFull);
  // The tablet's last answer (unrated faces of the middle of the order), and 7 other tablets'.
  std::vector<std::string> first;
  std::set<std::string> excluded;
  for (int i = 1; i < faces && first.size() < 5; i += 7) {
    if (i % 4 != 0) first.push_back(fmt::format("s{:05}", i));
  }
  for (int i = 2; i < faces && excluded.size() < 35; i += 3) {
    if (i % 4 != 0) excluded.insert(fmt::format("s{:05}", i));
  }
  const std::int64_t unrated = faces - (faces + 3) / 4;
  for (auto _ : state) {
    auto next = store->SurveyNextFor("bench-survey", 5, first, excluded);
    if (!next || next->faces.size() != 5 || next->remaining != unrated) std::abort();
    benchmark::DoNotOptimize(next->faces.data());
  }
}
BENCHMARK(BM_SurveyNextFor)->ArgName("faces")->Arg(64)->Arg(2000)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
