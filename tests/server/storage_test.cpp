// Tests of server/storage: the SQLite store, its migrations, identity checks and group
// commit (DESIGN §7, issues 6 and 8).
#include <sqlite3.h>
#include <stdlib.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <future>
#include <iterator>
#include <map>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <catch2/catch.hpp>

#include "server/http/problem.h"
#include "server/simulate/simulate.h"
#include "server/storage/group_commit.h"
#include "server/storage/migrations.h"
#include "server/storage/store.h"
#include "smiled/random.h"

namespace {

namespace fs = std::filesystem;
using smiled::StatusCode;
using namespace smiled::server::storage;

// A fresh directory under /tmp, removed with everything in it at scope exit.
class TempDir {
 public:
  TempDir() {
    std::string tmpl = (fs::temp_directory_path() / "smiled-storage-XXXXXX").string();
    char* p = mkdtemp(tmpl.data());
    REQUIRE(p != nullptr);
    path_ = p;
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  std::string File(const std::string& name) const { return (path_ / name).string(); }

 private:
  fs::path path_;
};

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void WriteAll(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// Runs SQL on the file directly, outside the store (to craft foreign/newer databases).
void RawExec(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  REQUIRE(sqlite3_open(path.c_str(), &db) == SQLITE_OK);
  char* err = nullptr;
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err);
  INFO((err != nullptr ? err : ""));
  sqlite3_free(err);
  sqlite3_close(db);
  REQUIRE(rc == SQLITE_OK);
}

std::int64_t RawInt(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  REQUIRE(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  REQUIRE(sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr) == SQLITE_OK);
  REQUIRE(sqlite3_step(st) == SQLITE_ROW);
  const std::int64_t v = sqlite3_column_int64(st, 0);
  sqlite3_finalize(st);
  sqlite3_close(db);
  return v;
}

StoreOptions Options(const std::string& path) {
  StoreOptions o;
  o.path = path;
  o.synchronous = Synchronous::kNormal;  // tests: speed; FULL is the default
  return o;
}

std::unique_ptr<Store> MustOpen(const StoreOptions& o) {
  auto s = Store::Open(o);
  if (!s) FAIL(s.error().ToString());
  return std::move(*s);
}

Face MakeFace(const std::string& id, double angle = 0.0) {
  Face f;
  f.id = id;
  f.label = "test " + id;
  f.features = smiled::FeatureVector(angle, 0.4, 0.08);
  return f;
}

Response MakeResponse(const std::string& id, const std::string& face, const std::string& who,
                      std::int64_t quality, const std::string& intent = "happy") {
  Response r;
  r.id = id;
  r.face_id = face;
  r.participant_id = who;
  r.quality = quality;
  r.intent = intent;
  r.created_at = "2026-12-12T10:15:00Z";
  return r;
}

void SeedFaces(Store& store, int n) {
  std::vector<Face> faces;
  for (int i = 0; i < n; ++i) faces.push_back(MakeFace(fmt::format("f{:03}", i), i));
  auto r = store.UpsertFaces(faces);
  REQUIRE(r);
  REQUIRE(r->created == n);
}

}  // namespace

TEST_CASE("storage: a new database is migrated and reopens with its data", "[storage]") {
  TempDir dir;
  const std::string path = dir.File("smiled.db");
  {
    auto store = MustOpen(Options(path));
    CHECK(store->open_report().created);
    CHECK(store->open_report().migrations.from_version == 0);
    CHECK(store->open_report().migrations.to_version == LatestSchemaVersion());
    REQUIRE(store->open_report().migrations.applied.size() ==
            static_cast<std::size_t>(LatestSchemaVersion()));
    CHECK(store->open_report().migrations.applied[0] == "migrations/0001_init.sql");
    SeedFaces(*store, 2);
    REQUIRE(store->InsertResponses({MakeResponse("r1", "f000", "p1", 5)}));
  }
  CHECK(RawInt(path, "PRAGMA user_version") == LatestSchemaVersion());
  CHECK(RawInt(path, "PRAGMA application_id") == kApplicationId);
  CHECK((!fs::exists(path + "-wal") || fs::file_size(path + "-wal") == 0));  // checkpointed
  {
    auto store = MustOpen(Options(path));
    CHECK_FALSE(store->open_report().created);
    CHECK(store->open_report().migrations.applied.empty());
    auto counts = store->GetCounts();
    REQUIRE(counts);
    CHECK(counts->faces == 2);
    CHECK(counts->responses == 1);
    auto face = store->GetFace("f000");
    REQUIRE(face);
    CHECK(face->aggregate.n == 1);
    CHECK(face->aggregate.mean == 5.0);
    CHECK(face->face.label == "test f000");
  }
  auto report = MigrateDatabase(Options(path));
  REQUIRE(report);
  CHECK(report->migrations.applied.empty());
  CHECK(report->migrations.to_version == LatestSchemaVersion());
}

TEST_CASE("storage: embedded migrations are numbered 1..N", "[storage]") {
  auto m = EmbeddedMigrations();
  REQUIRE(m);
  REQUIRE_FALSE(m->empty());
  for (std::size_t i = 0; i < m->size(); ++i) CHECK((*m)[i].version == std::int64_t(i) + 1);
}

TEST_CASE("storage: a file that is not SQLite is refused and left unchanged", "[storage]") {
  TempDir dir;
  const std::string path = dir.File("smiled.db");
  smiled::Rng rng = smiled::MakeRng(7);
  std::string bytes(8192, '\0');
  for (auto& ch : bytes) ch = static_cast<char>(rng() & 0xff);
  WriteAll(path, bytes);
  auto store = Store::Open(Options(path));
  REQUIRE_FALSE(store);
  CHECK(store.error().code() == StatusCode::kDataLoss);
  CHECK_THAT(store.error().message(), Catch::Contains("not a SQLite database"));
  CHECK(ReadAll(path) == bytes);
  CHECK_FALSE(fs::exists(path + "-wal"));

  SECTION("a truncated SQLite header too") {
    WriteAll(path, std::string("SQLite format 3\0abc", 19));
    auto again = Store::Open(Options(path));
    REQUIRE_FALSE(again);
    CHECK(again.error().code() == StatusCode::kDataLoss);
    CHECK(ReadAll(path).size() == 19);
  }
}

TEST_CASE("storage: a foreign SQLite database is refused and left unchanged", "[storage]") {
  TempDir dir;
  const std::string path = dir.File("other.db");
  RawExec(path,
          "CREATE TABLE accounts (id INTEGER PRIMARY KEY, owner TEXT);"
          "INSERT INTO accounts (owner) VALUES ('alice');");
  const std::string before = ReadAll(path);
  auto store = Store::Open(Options(path));
  REQUIRE_FALSE(store);
  CHECK(store.error().code() == StatusCode::kDataLoss);
  CHECK_THAT(store.error().message(), Catch::Contains("another application"));
  CHECK(ReadAll(path) == before);
  CHECK(RawInt(path, "SELECT count(*) FROM accounts") == 1);
}

TEST_CASE("storage: a database from a newer smiled is refused", "[storage]") {
  TempDir dir;
  const std::string path = dir.File("smiled.db");
  { MustOpen(Options(path)); }
  RawExec(path, fmt::format("PRAGMA user_version = {}", LatestSchemaVersion() + 1));
  const std::string before = ReadAll(path);
  auto store = Store::Open(Options(path));
  REQUIRE_FALSE(store);
  CHECK(store.error().code() == StatusCode::kFailedPrecondition);
  CHECK_THAT(store.error().message(), Catch::Contains("newer"));
  CHECK(ReadAll(path) == before);
}

TEST_CASE("storage: a corrupt database is refused at open", "[storage]") {
  TempDir dir;
  const std::string path = dir.File("smiled.db");
  {
    auto store = MustOpen(Options(path));
    SeedFaces(*store, 4);
    std::vector<Response> batch;
    for (int i = 0; i < 2000; ++i) {
      batch.push_back(MakeResponse(fmt::format("r{:05}", i), fmt::format("f{:03}", i % 4),
                                   fmt::format("p{}", i), 1 + i % 7));
    }
    REQUIRE(store->InsertResponses(batch));
  }
  std::string bytes = ReadAll(path);
  REQUIRE(bytes.size() > 8 * 4096);
  for (std::size_t i = 4 * 4096; i < 6 * 4096; ++i) bytes[i] = static_cast<char>(0xA5);
  WriteAll(path, bytes);
  auto store = Store::Open(Options(path));
  REQUIRE_FALSE(store);
  CHECK(store.error().code() == StatusCode::kDataLoss);
  INFO(store.error().message());
  CHECK(ReadAll(path) == bytes);
}

TEST_CASE("storage: a database in a missing or unwritable place is a clean error", "[storage]") {
  SECTION("missing directory") {
    auto store = Store::Open(Options("/nonexistent-smiled-dir/x/smiled.db"));
    REQUIRE_FALSE(store);
    CHECK(store.error().code() == StatusCode::kUnavailable);
    CHECK_THAT(store.error().message(), Catch::Contains("does not exist"));
  }
  SECTION("a directory nobody can create files in (/proc, even as root)") {
    auto store = Store::Open(Options("/proc/smiled-test.db"));
    REQUIRE_FALSE(store);
    CHECK(store.error().code() == StatusCode::kUnavailable);
    CHECK_THAT(store.error().message(), Catch::Contains("writable"));
  }
  SECTION("the path is a directory") {
    TempDir dir;
    auto store = Store::Open(Options(dir.File("")));
    REQUIRE_FALSE(store);
    CHECK(store.error().code() == StatusCode::kUnavailable);
  }
}

TEST_CASE("storage: options are validated", "[storage]") {
  StoreOptions o;
  CHECK(o.Validate().code() == StatusCode::kInvalidArgument);
  o.path = "x.db";
  CHECK(o.Validate().ok());
  o.max_readers = 0;
  CHECK(o.Validate().field() == "max_readers");
  CHECK(ParseSynchronous("FULL").value() == Synchronous::kFull);
  CHECK(ParseSynchronous("normal").value() == Synchronous::kNormal);
  CHECK(ParseSynchronous("Extra").value() == Synchronous::kExtra);
  CHECK_FALSE(ParseSynchronous("OFF"));
  CHECK_FALSE(ParseSynchronous("FULLY"));
  CHECK(SynchronousName(Synchronous::kFull) == "FULL");
  CHECK(SynchronousName(Synchronous::kExtra) == "EXTRA");
}

TEST_CASE("storage: MissingFaces names each unknown id once, in order", "[storage]") {
  TempDir dir;
  auto store = MustOpen(Options(dir.File("smiled.db")));
  REQUIRE(store->UpsertFaces({MakeFace("a"), MakeFace("b")}));
  auto missing = store->MissingFaces({"x", "a", "y", "x", "b", "z"});
  REQUIRE(missing);
  CHECK(*missing == std::vector<std::string>{"x", "y", "z"});
  missing = store->MissingFaces({});
  REQUIRE(missing);
  CHECK(missing->empty());
  missing = store->MissingFaces({"b", "a"});
  REQUIRE(missing);
  CHECK(missing->empty());
}

TEST_CASE("storage: faces upsert, get and list", "[storage]") {
  TempDir dir;
  auto store = MustOpen(Options(dir.File("smiled.db")));
  auto r = store->UpsertFaces({MakeFace("b"), MakeFace("a", 8.0)});
  REQUIRE(r);
  CHECK(r->created == 2);
  CHECK(r->updated == 0);
  Face changed = MakeFace("a", 16.0);
  changed.label = "renamed";
  r = store->UpsertFaces({changed});
  REQUIRE(r);
  CHECK(r->created == 0);
  CHECK(r->updated == 1);
  auto a = store->GetFace("a");
  REQUIRE(a);
  CHECK(a->face.label == "renamed");
  CHECK(a->face.features[smiled::kLipCornerAngle] == 16.0);
  CHECK(a->aggregate.n == 0);
  CHECK_FALSE(a->face.created_at.empty());
  auto list = store->ListFaces();
  REQUIRE(list);
  REQUIRE(list->size() == 2);
  CHECK((*list)[0].face.id == "a");
  CHECK((*list)[1].face.id == "b");
  auto missing = store->GetFace("zzz");
  REQUIRE_FALSE(missing);
  CHECK(missing.error().code() == StatusCode::kNotFound);

  Face bad = MakeFace("c");
  bad.features[smiled::kDentalShow] = std::nan("");
  auto rb = store->UpsertFaces({MakeFace("d"), bad});
  REQUIRE_FALSE(rb);
  CHECK(rb.error().code() == StatusCode::kInvalidArgument);
  CHECK(rb.error().field() == "faces[1].features.dental_show");
  CHECK_FALSE(store->GetFace("d"));  // all-or-nothing
}

TEST_CASE("storage: responses are idempotent, conflicts and bad items fail the batch",
          "[storage]") {
  TempDir dir;
  auto store = MustOpen(Options(dir.File("smiled.db")));
  SeedFaces(*store, 3);
  const std::vector<Response> batch = {MakeResponse("u1", "f000", "p1", 6),
                                       MakeResponse("u2", "f001", "p1", 2, "sad"),
                                       MakeResponse("u3", "f000", "p2", 4, "neutral")};
  auto first = store->InsertResponses(batch);
  REQUIRE(first);
  CHECK(first->accepted == 3);
  CHECK(first->duplicates == 0);
  const std::string fp = store->DataFingerprint().value();

  SECTION("a replay counts duplicates and changes nothing") {
    auto replay = store->InsertResponses(batch);
    REQUIRE(replay);
    CHECK(replay->accepted == 0);
    CHECK(replay->duplicates == 3);
    CHECK(store->GetCounts()->responses == 3);
    CHECK(store->DataFingerprint().value() == fp);
    auto f0 = store->GetFace("f000");
    REQUIRE(f0);
    CHECK(f0->aggregate.n == 2);
    CHECK(f0->aggregate.mean == 5.0);
  }
  SECTION("a partial replay stores only the new ones") {
    auto mixed = store->InsertResponses({batch[1], MakeResponse("u4", "f002", "p3", 7)});
    REQUIRE(mixed);
    CHECK(mixed->accepted == 1);
    CHECK(mixed->duplicates == 1);
    CHECK(store->GetCounts()->responses == 4);
    CHECK(store->DataFingerprint().value() != fp);
  }
  SECTION("same id, different content: AlreadyExists naming the index, nothing stored") {
    Response changed = batch[1];
    changed.quality = 3;
    auto conflict = store->InsertResponses({MakeResponse("u5", "f002", "p3", 7), changed});
    REQUIRE_FALSE(conflict);
    CHECK(conflict.error().code() == StatusCode::kAlreadyExists);
    CHECK(conflict.error().field() == "responses[1].id");
    CHECK_THAT(conflict.error().message(), Catch::Contains("quality"));
    CHECK(store->GetCounts()->responses == 3);
    CHECK(store->GetFace("f002")->aggregate.n == 0);
  }
  SECTION("unknown face: InvalidArgument naming the index, nothing stored") {
    auto bad = store->InsertResponses({MakeResponse("u6", "f002", "p3", 7),
                                       MakeResponse("u7", "f001", "p3", 7),
                                       MakeResponse("u8", "nope", "p3", 7)});
    REQUIRE_FALSE(bad);
    CHECK(bad.error().code() == StatusCode::kInvalidArgument);
    CHECK(bad.error().field() == "responses[2].face_id");
    CHECK_THAT(bad.error().message(), Catch::Contains("nope"));
    CHECK(store->GetCounts()->responses == 3);
    CHECK(store->DataFingerprint().value() == fp);
    CHECK(store->GetFace("f002")->aggregate.n == 0);
  }
  SECTION("an absurd quality is refused, not overflowed") {
    auto huge = store->InsertResponses({MakeResponse("u10", "f002", "p3", 1LL << 40)});
    REQUIRE_FALSE(huge);
    CHECK(huge.error().field() == "responses[0].quality");
  }
  SECTION("a duplicate id inside one batch counts once") {
    auto twice = store->InsertResponses(
        {MakeResponse("u9", "f002", "p3", 7), MakeResponse("u9", "f002", "p3", 7)});
    REQUIRE(twice);
    CHECK(twice->accepted == 1);
    CHECK(twice->duplicates == 1);
  }
  SECTION("an empty batch is fine") {
    auto none = store->InsertResponses({});
    REQUIRE(none);
    CHECK(none->accepted == 0);
  }
}

TEST_CASE("storage: aggregates equal a recomputation from the raw responses", "[storage]") {
  TempDir dir;
  const std::string path = dir.File("smiled.db");
  auto store = MustOpen(Options(path));
  auto sim = smiled::server::simulate::Simulate();
  REQUIRE(sim);
  REQUIRE(store->UpsertFaces(sim->faces));
  // Uneven batches, so per-batch merges (Chan et al.) are exercised.
  smiled::Rng rng = smiled::MakeRng(99);
  std::size_t at = 0;
  while (at < sim->responses.size()) {
    const std::size_t n =
        std::min<std::size_t>(1 + smiled::UniformIndex(rng, 400), sim->responses.size() - at);
    std::vector<Response> batch(sim->responses.begin() + static_cast<std::ptrdiff_t>(at),
                                sim->responses.begin() + static_cast<std::ptrdiff_t>(at + n));
    auto r = store->InsertResponses(batch);
    REQUIRE(r);
    REQUIRE(r->accepted == static_cast<std::int64_t>(n));
    at += n;
  }
  // Recompute from the raw rows (two-pass, in long double).
  std::map<std::string, std::vector<std::int64_t>> scores;
  std::map<std::string, std::map<std::string, std::int64_t>> intents;
  for (const auto& r : sim->responses) {
    scores[r.face_id].push_back(r.quality);
    ++intents[r.face_id][r.intent];
  }
  auto snap = store->ReadTrainingSnapshot();
  REQUIRE(snap);
  CHECK(snap->responses == 10000);
  CHECK(RawInt(path, "SELECT count(*) FROM responses") == 10000);
  REQUIRE(snap->faces.size() == 64);
  for (const auto& f : snap->faces) {
    const auto& xs = scores[f.face.id];
    long double sum = 0;
    for (auto x : xs) sum += static_cast<long double>(x);
    const long double mean = sum / static_cast<long double>(xs.size());
    long double ss = 0;
    for (auto x : xs)
      ss += (static_cast<long double>(x) - mean) * (static_cast<long double>(x) - mean);
    const double var = static_cast<double>(ss / static_cast<long double>(xs.size() - 1));
    INFO(f.face.id);
    CHECK(f.aggregate.n == static_cast<std::int64_t>(xs.size()));
    CHECK(f.aggregate.mean == Approx(static_cast<double>(mean)).epsilon(1e-13));
    CHECK(f.aggregate.variance() == Approx(var).epsilon(1e-12));
    CHECK(f.aggregate.se() ==
          Approx(std::sqrt(var / static_cast<double>(xs.size()))).epsilon(1e-12));
    CHECK(f.aggregate.intents == intents[f.face.id]);
    auto core = f.aggregate.ToAggregate();
    REQUIRE(core);
    CHECK(core->n() == f.aggregate.n);
  }
  // Same data inserted in another order: the same fingerprint.
  TempDir dir2;
  auto other = MustOpen(Options(dir2.File("smiled.db")));
  REQUIRE(other->UpsertFaces(sim->faces));
  std::vector<Response> reversed(sim->responses.rbegin(), sim->responses.rend());
  REQUIRE(other->InsertResponses(reversed));
  CHECK(other->DataFingerprint().value() == snap->fingerprint);
  // ... and bit for bit the same moments (issue 19: the running moments differed in the last
  // bit with the arrival order, so the same fingerprint could train different bins). The
  // oracle is the exact rational mean S / n and m2 = (n SS - S^2) / n, rounded once each.
  auto snap2 = other->ReadTrainingSnapshot();
  REQUIRE(snap2);
  REQUIRE(snap2->faces.size() == snap->faces.size());
  for (std::size_t i = 0; i < snap->faces.size(); ++i) {
    const auto& a = snap->faces[i].aggregate;
    const auto& b = snap2->faces[i].aggregate;
    INFO(snap->faces[i].face.id);
    CHECK(a.mean == b.mean);
    CHECK(a.m2 == b.m2);
    const auto& xs = scores[snap->faces[i].face.id];
    std::int64_t s1 = 0, s2 = 0;
    for (auto x : xs) {
      s1 += x;
      s2 += x * x;
    }
    const auto n = static_cast<std::int64_t>(xs.size());
    CHECK(a.mean == static_cast<double>(s1) / static_cast<double>(n));
    CHECK(a.m2 == static_cast<double>(n * s2 - s1 * s1) / static_cast<double>(n));
  }
}

TEST_CASE("storage: concurrent submitters share transactions (group commit)", "[storage]") {
  TempDir dir;
  auto store = MustOpen(Options(dir.File("smiled.db")));
  SeedFaces(*store, 16);
  constexpr int kThreads = 8;
  constexpr int kBatches = 200;
  constexpr int kPerBatch = 5;
  std::atomic<std::int64_t> accepted{0};
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int b = 0; b < kBatches; ++b) {
        std::vector<Response> batch;
        for (int i = 0; i < kPerBatch; ++i) {
          batch.push_back(MakeResponse(fmt::format("t{}-b{}-i{}", t, b, i),
                                       fmt::format("f{:03}", (t + b + i) % 16),
                                       fmt::format("p{}-b{}-i{}", t, b, i), 1 + (b + i) % 7));
        }
        auto r = store->InsertResponses(std::move(batch));
        if (r) {
          accepted += r->accepted;
        } else {
          ++failures;
        }
      }
    });
  }
  for (auto& th : threads) th.join();
  CHECK(failures == 0);
  CHECK(accepted == kThreads * kBatches * kPerBatch);
  CHECK(store->GetCounts()->responses == kThreads * kBatches * kPerBatch);
  const auto stats = store->writer_stats();
  CHECK(stats.jobs_succeeded == 1 + kThreads * kBatches);  // + the face upsert
  CHECK(stats.transactions < stats.jobs_submitted);
  CHECK(stats.max_jobs_in_transaction > 1);
  INFO("transactions " << stats.transactions << " for " << stats.jobs_submitted << " jobs");
  CHECK(stats.failed_transactions == 0);
}

TEST_CASE("storage: a failing job in a group does not spoil the others", "[storage]") {
  TempDir dir;
  auto store = MustOpen(Options(dir.File("smiled.db")));
  SeedFaces(*store, 2);
  std::vector<std::thread> threads;
  std::atomic<int> ok{0}, bad{0};
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&, t] {
      for (int b = 0; b < 50; ++b) {
        const bool poison = (b % 5 == 0);
        auto r = store->InsertResponses(
            {MakeResponse(fmt::format("g{}-{}", t, b), "f000", fmt::format("p{}-{}", t, b), 3),
             MakeResponse(fmt::format("h{}-{}", t, b), poison ? "missing" : "f001",
                          fmt::format("p{}-{}", t, b), 4)});
        if (r) {
          ++ok;
        } else {
          REQUIRE(r.error().code() == StatusCode::kInvalidArgument);
          ++bad;
        }
      }
    });
  }
  for (auto& th : threads) th.join();
  CHECK(ok == 8 * 40);
  CHECK(bad == 8 * 10);
  CHECK(store->GetCounts()->responses == 2 * 8 * 40);
  CHECK(store->GetFace("f000")->aggregate.n == 8 * 40);
}

TEST_CASE("storage: a full disk answers Unavailable and acknowledges nothing", "[storage]") {
  TempDir dir;
  const std::string path = dir.File("smiled.db");
  {
    auto store = MustOpen(Options(path));
    SeedFaces(*store, 4);
  }
  const std::int64_t pages = RawInt(path, "PRAGMA page_count");
  StoreOptions o = Options(path);
  o.max_page_count = pages + 2;  // a "disk" with two free pages
  auto store = MustOpen(o);
  std::vector<Response> big;
  for (int i = 0; i < 3000; ++i) {
    big.push_back(MakeResponse(fmt::format("{:036}", i), fmt::format("f{:03}", i % 4),
                               fmt::format("participant-{}", i), 1 + i % 7));
  }
  auto r = store->InsertResponses(big);
  REQUIRE_FALSE(r);
  CHECK(r.error().code() == StatusCode::kUnavailable);
  CHECK_THAT(r.error().message(), Catch::Contains("full"));
  CHECK(store->GetCounts()->responses == 0);
  CHECK(store->GetFace("f000")->aggregate.n == 0);
  CHECK(store->writer_stats().failed_transactions == 1);
  // The store stays usable: a small write fits.
  auto small = store->InsertResponses({MakeResponse("s1", "f000", "p", 5)});
  REQUIRE(small);
  CHECK(small->accepted == 1);
  store->Close();
  CHECK(RawInt(path, "SELECT count(*) FROM responses") == 1);
}

TEST_CASE("storage: survey next is the least-rated face the participant has not rated",
          "[storage]") {
  TempDir dir;
  auto store = MustOpen(Options(dir.File("smiled.db")));
  SeedFaces(*store, 3);  // f000 f001 f002
  auto next = store->SurveyNext("p1");
  REQUIRE(next);
  REQUIRE(next->has_value());
  CHECK((*next)->face.id == "f000");  // all at n=0: smallest id
  REQUIRE(store->InsertResponses({MakeResponse("a", "f000", "p2", 5),
                                  MakeResponse("b", "f001", "p2", 5),
                                  MakeResponse("c", "f001", "p3", 5)}));
  // n: f000=1, f001=2, f002=0
  CHECK(store->SurveyNext("p1").value()->face.id == "f002");
  REQUIRE(store->InsertResponses({MakeResponse("d", "f002", "p1", 5)}));
  // p1 rated f002; least-rated of the rest is f000 (n=1)
  CHECK(store->SurveyNext("p1").value()->face.id == "f000");
  CHECK(store->SurveyNext("p1").value()->aggregate.n == 1);
  REQUIRE(store->InsertResponses(
      {MakeResponse("e", "f000", "p1", 5), MakeResponse("f", "f001", "p1", 5)}));
  auto done = store->SurveyNext("p1");
  REQUIRE(done);
  CHECK_FALSE(done->has_value());
  CHECK(store->SurveyNext("p2").value()->face.id == "f002");
}

TEST_CASE("storage: survey next faces lists the next N in the same order (issue 18)", "[storage]") {
  TempDir dir;
  auto store = MustOpen(Options(dir.File("smiled.db")));
  CHECK(store->SurveyNextFaces("p1", 5).value().empty());  // no faces at all
  SeedFaces(*store, 4);                                    // f000 f001 f002 f003
  REQUIRE(store->InsertResponses(
      {MakeResponse("a", "f000", "p2", 5), MakeResponse("b", "f001", "p2", 5),
       MakeResponse("c", "f001", "p3", 5), MakeResponse("d", "f003", "p1", 5)}));
  // n: f000=1, f001=2, f002=0, f003=1 (rated by p1)
  auto ids = [&](const std::string& p, int limit) {
    std::vector<std::string> out;
    auto faces = store->SurveyNextFaces(p, limit);
    REQUIRE(faces);
    for (const auto& f : *faces) out.push_back(f.face.id);
    return out;
  };
  CHECK(ids("p1", 10) == std::vector<std::string>{"f002", "f000", "f001"});
  CHECK(ids("p1", 2) == std::vector<std::string>{"f002", "f000"});
  CHECK(ids("p1", 1) == std::vector<std::string>{store->SurveyNext("p1").value()->face.id});
  CHECK(ids("p9", 10) == std::vector<std::string>{"f002", "f000", "f003", "f001"});
  CHECK(store->SurveyNextFaces("p1", 10).value()[1].aggregate.n == 1);
  CHECK_FALSE(store->SurveyNextFaces("p1", 0));
}

TEST_CASE("storage: survey next for a hand-out matches a brute-force oracle (issue 15)",
          "[storage]") {
  // SurveyNextFor against an oracle kept by the test: which faces each participant rated,
  // each face's n, the order (n, id), then `first` unrated and not excluded, then that order
  // skipping `excluded`, `limit` at most; `remaining` = the participant's unrated faces.
  TempDir dir;
  auto store = MustOpen(Options(dir.File("smiled.db")));
  constexpr int kFaces = 60;
  SeedFaces(*store, kFaces);
  const auto face = [](std::uint64_t i) { return fmt::format("f{:03}", i); };
  smiled::Rng rng = smiled::MakeRng(15);
  std::map<std::string, std::set<std::string>> rated;  // participant -> faces
  std::map<std::string, std::int64_t> n;               // face -> ratings
  std::vector<Response> batch;
  for (int k = 0; k < 400; ++k) {
    const std::string who = fmt::format("p{}", smiled::UniformIndex(rng, 12));
    const std::string f = face(smiled::UniformIndex(rng, kFaces - 4));  // f056..f059: never
    if (!rated[who].insert(f).second) continue;
    ++n[f];
    batch.push_back(MakeResponse(fmt::format("r{}", k), f, who, 4));
  }
  REQUIRE(store->InsertResponses(std::move(batch)));
  for (int round = 0; round < 200; ++round) {
    const std::string who = fmt::format("p{}", smiled::UniformIndex(rng, 13));  // p12: none
    const int limit = 1 + static_cast<int>(smiled::UniformIndex(rng, 12));
    std::vector<std::string> first;
    std::set<std::string> excluded;
    for (std::uint64_t i = smiled::UniformIndex(rng, 8); i > 0; --i) {
      first.push_back(face(smiled::UniformIndex(rng, kFaces + 2)));  // f060, f061: unknown
    }
    for (std::uint64_t i = smiled::UniformIndex(rng, 3) * smiled::UniformIndex(rng, 20); i > 0;
         --i) {
      excluded.insert(face(smiled::UniformIndex(rng, kFaces)));
    }
    std::vector<std::pair<std::int64_t, std::string>> order;
    for (std::uint64_t i = 0; i < kFaces; ++i) {
      if (rated[who].count(face(i)) == 0) order.emplace_back(n[face(i)], face(i));
    }
    std::sort(order.begin(), order.end());
    std::set<std::string> unrated;
    for (const auto& o : order) unrated.insert(o.second);
    std::vector<std::string> want;
    auto take = [&](const std::string& id) {
      if (static_cast<int>(want.size()) < limit && unrated.count(id) != 0 &&
          excluded.count(id) == 0 && std::find(want.begin(), want.end(), id) == want.end()) {
        want.push_back(id);
      }
    };
    for (const auto& id : first) take(id);
    for (const auto& o : order) take(o.second);
    auto got = store->SurveyNextFor(who, limit, first, excluded);
    REQUIRE(got);
    std::vector<std::string> ids;
    for (const auto& f : got->faces) {
      ids.push_back(f.face.id);
      CHECK(f.aggregate.n == n[f.face.id]);
    }
    INFO("round " << round << ", participant " << who << ", limit " << limit);
    CHECK(ids == want);
    CHECK(got->remaining == static_cast<std::int64_t>(order.size()));
  }
}

TEST_CASE("storage: models round trip and survive a reopen", "[storage]") {
  TempDir dir;
  const std::string path = dir.File("smiled.db");
  {
    auto store = MustOpen(Options(path));
    CHECK_FALSE(store->LatestModel().value().has_value());
    auto v1 = store->SaveModel({0, "", "fp-1", R"({"k":2})"});
    REQUIRE(v1);
    CHECK(*v1 == 1);
    auto v2 = store->SaveModel({0, "2026-01-01T00:00:00Z", "fp-2", R"({"k":4})"});
    REQUIRE(v2);
    CHECK(*v2 == 2);
    auto taken = store->SaveModel({2, "", "fp-x", "{}"});
    REQUIRE_FALSE(taken);
    CHECK(taken.error().code() == StatusCode::kAlreadyExists);
    auto v10 = store->SaveModel({10, "", "fp-10", R"({"k":3})"});
    REQUIRE(v10);
    CHECK(*v10 == 10);
  }
  auto store = MustOpen(Options(path));
  auto latest = store->LatestModel();
  REQUIRE(latest);
  REQUIRE(latest->has_value());
  CHECK((*latest)->version == 10);
  CHECK((*latest)->json == R"({"k":3})");
  auto v2 = store->GetModel(2);
  REQUIRE(v2);
  CHECK(v2->created_at == "2026-01-01T00:00:00Z");
  CHECK(v2->fingerprint == "fp-2");
  CHECK(v2->json == R"({"k":4})");
  auto list = store->ListModels();
  REQUIRE(list);
  REQUIRE(list->size() == 3);
  CHECK((*list)[0].version == 1);
  CHECK((*list)[2].version == 10);
  CHECK((*list)[1].json_bytes == 7);
  CHECK(store->GetModel(5).error().code() == StatusCode::kNotFound);
  CHECK(store->SaveModel({0, "", "fp", "{}"}).value() == 11);
}

TEST_CASE("storage: rigs round trip, list and delete", "[storage]") {
  TempDir dir;
  auto store = MustOpen(Options(dir.File("smiled.db")));
  const std::string glb("glTF\x02\x00\x00\x00\x00\xff binary", 18);
  auto created = store->PutRig({"rig_b", "facecap", "glb", glb, ""});
  REQUIRE(created);
  CHECK(*created);
  REQUIRE(store->PutRig({"rig_a", "compact", "compact-json", R"({"neutral":{}})", ""}));
  auto replaced = store->PutRig({"rig_b", "facecap2", "glb", glb + "x", ""});
  REQUIRE(replaced);
  CHECK_FALSE(*replaced);
  auto rig = store->GetRig("rig_b");
  REQUIRE(rig);
  CHECK(rig->name == "facecap2");
  CHECK(rig->data == glb + "x");
  CHECK(rig->data.size() == 19);
  auto list = store->ListRigs();
  REQUIRE(list);
  REQUIRE(list->size() == 2);
  CHECK((*list)[0].id == "rig_a");
  CHECK((*list)[1].data_bytes == 19);
  CHECK(store->DeleteRig("rig_b").ok());
  CHECK(store->DeleteRig("rig_b").code() == StatusCode::kNotFound);
  CHECK(store->GetRig("rig_b").error().code() == StatusCode::kNotFound);
  CHECK(store->PutRig({"", "x", "glb", "", ""}).error().code() == StatusCode::kInvalidArgument);
}

TEST_CASE("storage: a rig's GLB asset: first kept, survives a restart, deleted with the rig",
          "[storage]") {
  TempDir dir;
  const std::string glb("glTF\x02\x00\x00\x00\x00\xff asset", 17);
  {
    auto store = MustOpen(Options(dir.File("smiled.db")));
    CHECK(store->PutRigAsset({"rig_g", 2, glb}).error().code() == StatusCode::kNotFound);
    REQUIRE(store->PutRig({"rig_g", "facecap", "glb", "{}", ""}));
    REQUIRE(store->PutRig({"rig_j", "compact", "json", "{}", ""}));
    auto none = store->GetRigAsset("rig_j");
    REQUIRE(none);
    CHECK_FALSE(none->has_value());
    auto first = store->PutRigAsset({"rig_g", 2, glb});
    REQUIRE(first);
    CHECK(*first);
    auto second = store->PutRigAsset({"rig_g", 0, "other"});
    REQUIRE(second);
    CHECK_FALSE(*second);
  }
  auto store = MustOpen(Options(dir.File("smiled.db")));
  auto kept = store->GetRigAsset("rig_g");
  REQUIRE(kept);
  REQUIRE(kept->has_value());
  CHECK((*kept)->mesh == 2);
  CHECK((*kept)->glb == glb);
  // Re-registering the rig (an update of its row) keeps the asset; deleting it drops it.
  REQUIRE(store->PutRig({"rig_g", "facecap2", "glb", "{}", ""}));
  CHECK(store->GetRigAsset("rig_g")->has_value());
  CHECK(store->DeleteRig("rig_g").ok());
  // No rig, no asset: NotFound (not "a rig without a GLB"), so a call racing the delete
  // answers 404.
  auto gone = store->GetRigAsset("rig_g");
  REQUIRE_FALSE(gone);
  CHECK(gone.error().code() == smiled::StatusCode::kNotFound);
}

TEST_CASE("storage: the trainer snapshot and fingerprint", "[storage]") {
  TempDir dir;
  auto store = MustOpen(Options(dir.File("smiled.db")));
  auto empty = store->ReadTrainingSnapshot();
  REQUIRE(empty);
  CHECK(empty->faces.empty());
  CHECK(empty->responses == 0);
  SeedFaces(*store, 2);
  const std::string fp0 = store->DataFingerprint().value();
  CHECK(fp0 != empty->fingerprint);
  REQUIRE(store->InsertResponses(
      {MakeResponse("a", "f000", "p", 2), MakeResponse("b", "f000", "q", 6, "neutral")}));
  auto snap = store->ReadTrainingSnapshot();
  REQUIRE(snap);
  CHECK(snap->responses == 2);
  REQUIRE(snap->faces.size() == 2);
  CHECK(snap->faces[0].aggregate.n == 2);
  CHECK(snap->faces[0].aggregate.mean == 4.0);
  CHECK(snap->faces[0].aggregate.variance() == 8.0);
  CHECK(snap->faces[0].aggregate.se() == Approx(2.0));
  CHECK(snap->faces[0].aggregate.intents.at("neutral") == 1);
  CHECK(snap->faces[1].aggregate.n == 0);
  CHECK(snap->fingerprint != fp0);
  CHECK_THAT(snap->fingerprint, Catch::StartsWith("v1-r2-"));
  // Moving a face changes the trainer input, hence the fingerprint; a label does not.
  Face relabelled = MakeFace("f001", 1);
  relabelled.label = "new label";
  REQUIRE(store->UpsertFaces({relabelled}));
  CHECK(store->DataFingerprint().value() == snap->fingerprint);
  REQUIRE(store->UpsertFaces({MakeFace("f001", 12.0)}));
  CHECK(store->DataFingerprint().value() != snap->fingerprint);
}

TEST_CASE("storage: calls after Close answer Unavailable", "[storage]") {
  TempDir dir;
  auto store = MustOpen(Options(dir.File("smiled.db")));
  SeedFaces(*store, 1);
  store->Close();
  store->Close();  // idempotent
  auto r = store->InsertResponses({MakeResponse("a", "f000", "p", 2)});
  REQUIRE_FALSE(r);
  CHECK(r.error().code() == StatusCode::kUnavailable);
  CHECK(store->GetCounts().error().code() == StatusCode::kUnavailable);
}

TEST_CASE("storage: FULL synchronous and a fixed clock", "[storage]") {
  TempDir dir;
  StoreOptions o = Options(dir.File("smiled.db"));
  o.synchronous = Synchronous::kFull;
  o.clock = [] { return std::chrono::system_clock::time_point(std::chrono::seconds(1772442000)); };
  auto store = MustOpen(o);
  SeedFaces(*store, 1);
  CHECK(store->GetFace("f000")->face.created_at == "2026-03-02T09:00:00.000Z");
  CHECK(FormatRfc3339(std::chrono::system_clock::time_point(std::chrono::milliseconds(1234))) ==
        "1970-01-01T00:00:01.234Z");
}

TEST_CASE("storage: a full write queue answers Unavailable at once and stores nothing",
          "[storage]") {
  TempDir dir;
  auto conn = smiled::server::storage::Connection::Open(dir.File("queue.db"),
                                                        SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  REQUIRE(conn);
  REQUIRE((*conn)->Exec("CREATE TABLE t (v INTEGER)").ok());
  GroupCommitOptions options;
  options.max_queued_jobs = 1;
  GroupCommitWriter writer(std::move(*conn), options);

  // The first job holds the writer thread until released; the second waits in the queue.
  std::promise<void> started;
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  auto insert = [](int v) {
    return [v](smiled::server::storage::Connection& c) {
      return c.Exec("INSERT INTO t (v) VALUES (" + std::to_string(v) + ")");
    };
  };
  auto first = writer.Submit([&](smiled::server::storage::Connection& c) {
    started.set_value();
    released.wait();
    return insert(1)(c);
  });
  started.get_future().wait();
  auto second = writer.Submit(insert(2));
  auto third = writer.Submit(insert(3));
  REQUIRE(third.wait_for(std::chrono::seconds(0)) == std::future_status::ready);
  const smiled::Status refused = third.get();
  CHECK(refused.code() == StatusCode::kUnavailable);
  CHECK(refused.message().find("write queue is full") != std::string::npos);
  CHECK(smiled::server::HttpStatusFor(refused.code()) == 503);

  release.set_value();
  CHECK(first.get().ok());
  CHECK(second.get().ok());
  CHECK(writer.Stop().ok());
  CHECK(RawInt(dir.File("queue.db"), "SELECT count(*) FROM t") == 2);
  CHECK(RawInt(dir.File("queue.db"), "SELECT count(*) FROM t WHERE v = 3") == 0);
}

TEST_CASE("storage: response ids are compared and stored in lower case (issue 14)", "[storage]") {
  TempDir dir;
  auto store = MustOpen(Options(dir.File("case.db")));
  SeedFaces(*store, 2);
  const std::string lower = "0d9f3c5e-7a51-4c1e-9b1e-2f6a9c1d4e77";
  const std::string upper = "0D9F3C5E-7A51-4C1E-9B1E-2F6A9C1D4E77";
  REQUIRE(store->InsertResponses({MakeResponse(upper, "f000", "p1", 5)})->accepted == 1);
  CHECK(RawInt(dir.File("case.db"), "SELECT count(*) FROM responses WHERE id = '" + lower + "'") ==
        1);
  auto replay = store->InsertResponses({MakeResponse(lower, "f000", "p1", 5)});
  REQUIRE(replay);
  CHECK(replay->accepted == 0);
  CHECK(replay->duplicates == 1);
  auto mixed = store->InsertResponses(
      {MakeResponse("0d9F3c5E-7a51-4c1e-9b1e-2f6a9c1d4e77", "f000", "p1", 5)});
  REQUIRE(mixed);
  CHECK(mixed->duplicates == 1);
  auto other = store->InsertResponses({MakeResponse(lower, "f000", "p1", 6)});
  REQUIRE_FALSE(other);
  CHECK(other.error().code() == StatusCode::kAlreadyExists);
  CHECK(other.error().field() == "responses[0].id");
  CHECK(store->GetCounts()->responses == 1);
  CHECK(store->GetFace("f000")->aggregate.n == 1);
  // Within one batch too.
  auto both = store->InsertResponses(
      {MakeResponse("aaaaaaaa-7a51-4c1e-9b1e-2f6a9c1d4e77", "f001", "p1", 3),
       MakeResponse("AAAAAAAA-7A51-4C1E-9B1E-2F6A9C1D4E77", "f001", "p1", 3)});
  REQUIRE(both);
  CHECK(both->accepted == 1);
  CHECK(both->duplicates == 1);
  CHECK(store->GetFace("f001")->aggregate.n == 1);
}

TEST_CASE("storage: replays compare created_at as an instant (issue 14)", "[storage]") {
  TempDir dir;
  auto store = MustOpen(Options(dir.File("instant.db")));
  SeedFaces(*store, 1);
  Response r = MakeResponse("11111111-2222-4333-8444-555555555555", "f000", "p1", 5);
  r.created_at = "2026-12-12T10:15:00Z";
  REQUIRE(store->InsertResponses({r})->accepted == 1);
  Response same = r;
  same.created_at = "2026-12-12T11:15:00+01:00";
  auto dup = store->InsertResponses({same});
  REQUIRE(dup);
  CHECK(dup->duplicates == 1);
  same.created_at = "2026-12-12T10:15:00.000z";
  CHECK(store->InsertResponses({same})->duplicates == 1);
  Response later = r;
  later.created_at = "2026-12-12T10:15:00+01:00";  // an hour earlier
  auto conflict = store->InsertResponses({later});
  REQUIRE_FALSE(conflict);
  CHECK(conflict.error().code() == StatusCode::kAlreadyExists);
  CHECK_THAT(conflict.error().message(), Catch::Contains("created_at"));
  CHECK(store->GetCounts()->responses == 1);
}

TEST_CASE("storage: shown_ms is stored and part of the idempotency check (issue 18)", "[storage]") {
  TempDir dir;
  const std::string path = dir.File("shown.db");
  auto store = MustOpen(Options(path));
  SeedFaces(*store, 1);
  Response with = MakeResponse("11111111-2222-4333-8444-000000000001", "f000", "p1", 5);
  with.shown_ms = 1234;
  Response without = MakeResponse("11111111-2222-4333-8444-000000000002", "f000", "p2", 6);
  REQUIRE(store->InsertResponses({with, without})->accepted == 2);
  CHECK(RawInt(path, "SELECT shown_ms FROM responses WHERE id LIKE '%0001'") == 1234);
  CHECK(RawInt(path, "SELECT shown_ms IS NULL FROM responses WHERE id LIKE '%0002'") == 1);
  CHECK(store->InsertResponses({with, without})->duplicates == 2);

  std::vector<ResponseConflict> conflicts;
  Response changed = with;
  changed.shown_ms = 1235;
  Response added = without;
  added.shown_ms = 0;
  Response dropped = with;
  dropped.shown_ms.reset();
  auto bad = store->InsertResponses({changed}, &conflicts);
  REQUIRE_FALSE(bad);
  CHECK(bad.error().code() == StatusCode::kAlreadyExists);
  REQUIRE(conflicts.size() == 1);
  CHECK(conflicts[0].differs == "shown_ms");
  CHECK_FALSE(store->InsertResponses({added}));
  CHECK_FALSE(store->InsertResponses({dropped}));

  Response negative = MakeResponse("11111111-2222-4333-8444-000000000003", "f000", "p3", 5);
  negative.shown_ms = -1;
  auto neg = store->InsertResponses({negative});
  REQUIRE_FALSE(neg);
  CHECK(neg.error().code() == StatusCode::kInvalidArgument);
  CHECK(neg.error().field() == "responses[0].shown_ms");
  CHECK(store->GetCounts()->responses == 2);
}

TEST_CASE("storage: a conflict lists every conflicting item (issue 14)", "[storage]") {
  TempDir dir;
  auto store = MustOpen(Options(dir.File("conflicts.db")));
  SeedFaces(*store, 2);
  const Response a = MakeResponse("11111111-2222-4333-8444-00000000000a", "f000", "p1", 5);
  const Response b = MakeResponse("11111111-2222-4333-8444-00000000000b", "f001", "p1", 5);
  REQUIRE(store->InsertResponses({a, b}));
  Response a2 = a;
  a2.quality = 2;
  Response b2 = b;
  b2.intent = "sad";
  b2.participant_id = "p9";
  const Response fresh = MakeResponse("11111111-2222-4333-8444-00000000000c", "f000", "p2", 4);
  Response fresh2 = fresh;
  fresh2.quality = 1;
  std::vector<ResponseConflict> conflicts;
  auto r = store->InsertResponses({a2, fresh, a, b2, fresh2}, &conflicts);
  REQUIRE_FALSE(r);
  CHECK(r.error().code() == StatusCode::kAlreadyExists);
  CHECK(r.error().field() == "responses[0].id");
  CHECK_THAT(r.error().message(), Catch::Contains("2 more"));
  REQUIRE(conflicts.size() == 3);
  CHECK(conflicts[0].index == 0);
  CHECK(conflicts[0].differs == "quality");
  CHECK(conflicts[1].index == 3);
  CHECK(conflicts[1].id == b.id);
  CHECK(conflicts[1].differs == "participant_id, intent");
  CHECK_FALSE(conflicts[0].earlier);  // stored before the batch
  CHECK(conflicts[2].index == 4);     // the same id earlier in the batch
  CHECK(conflicts[2].earlier == std::optional<std::size_t>(1));
  CHECK(store->GetCounts()->responses == 2);
  CHECK(store->GetFace("f000")->aggregate.n == 1);
  // A later success leaves the list empty.
  REQUIRE(store->InsertResponses({fresh}, &conflicts));
  CHECK(conflicts.empty());
}

TEST_CASE("storage: migration 0002 merges response ids that differ by case (issue 14)",
          "[storage]") {
  TempDir dir;
  const std::string path = dir.File("old.db");
  auto migrations = EmbeddedMigrations();
  REQUIRE(migrations);
  REQUIRE(migrations->size() >= 2);
  // A database as the schema-1 smiled left it, with the case defect in it: f1 counted the
  // same UUID twice (seq 1 and 2), f2 is clean.
  RawExec(path,
          std::string((*migrations)[0].sql) +
              fmt::format("PRAGMA application_id = {}; PRAGMA user_version = 1;", kApplicationId));
  RawExec(path, R"sql(
    INSERT INTO faces (id, lip_corner_angle, lip_corner_extension, dental_show, created_at,
                       updated_at) VALUES
      ('f1', 0, 0.4, 0.08, '2026-01-01T00:00:00Z', '2026-01-01T00:00:00Z'),
      ('f2', 8, 0.4, 0.08, '2026-01-01T00:00:00Z', '2026-01-01T00:00:00Z'),
      ('f3', 9, 0.4, 0.08, '2026-01-01T00:00:00Z', '2026-01-01T00:00:00Z');
    INSERT INTO responses (seq, id, face_id, participant_id, quality, intent, created_at,
                           received_at) VALUES
      (1, 'AAAAAAAA-2222-4333-8444-555555555555', 'f1', 'p1', 5, 'happy',
       '2026-12-12T10:15:00Z', '2026-12-12T10:15:01Z'),
      (2, 'aaaaaaaa-2222-4333-8444-555555555555', 'f1', 'p1', 7, 'sad',
       '2026-12-12T10:15:00Z', '2026-12-12T10:15:02Z'),
      (3, 'Bbbbbbbb-2222-4333-8444-555555555555', 'f2', 'p1', 3, 'happy',
       '2026-12-12T10:15:00Z', '2026-12-12T10:15:03Z'),
      (4, 'cccccccc-2222-4333-8444-555555555555', 'f1', 'p2', 4, 'happy',
       '2026-12-12T10:15:00Z', '2026-12-12T10:15:04Z'),
      (5, 'dddddddd-2222-4333-8444-555555555555', 'f3', 'p2', 2, 'sad',
       '2026-12-12T10:15:00Z', '2026-12-12T10:15:05Z'),
      (6, 'DDDDDDDD-2222-4333-8444-555555555555', 'f3', 'p2', 2, 'sad',
       '2026-12-12T10:15:00Z', '2026-12-12T10:15:06Z');
    INSERT INTO face_aggregates VALUES
      ('f1', 3, 5.333333333333333, 4.666666666666667, 16, 90),
      ('f2', 1, 3.0, 0.0, 3, 9),
      ('f3', 2, 2.0, 0.0, 4, 8);
    INSERT INTO face_intents VALUES ('f1', 'happy', 2), ('f1', 'sad', 1), ('f2', 'happy', 1),
      ('f3', 'sad', 2);
  )sql");

  auto store = MustOpen(Options(path));
  CHECK(store->open_report().migrations.from_version == 1);
  CHECK(store->open_report().migrations.to_version == LatestSchemaVersion());
  CHECK(store->open_report().migrations.applied.at(0) ==
        "migrations/0002_response_ids_shown_ms.sql");
  CHECK(store->GetCounts()->responses == 4);
  CHECK(RawInt(path, "SELECT count(*) FROM responses WHERE id <> lower(id)") == 0);
  CHECK(RawInt(path, "SELECT count(*) FROM responses WHERE seq IN (1, 3, 4, 5)") == 4);
  CHECK(RawInt(path, "SELECT count(*) FROM responses WHERE shown_ms IS NOT NULL") == 0);

  // The first stored row of the pair is kept, and f1's aggregate is that of (5, 4).
  auto f1 = store->GetFace("f1");
  REQUIRE(f1);
  CHECK(f1->aggregate.n == 2);
  CHECK(f1->aggregate.sum_quality == 9);
  CHECK(f1->aggregate.sum_quality_sq == 41);
  CHECK(f1->aggregate.mean == Approx(4.5));
  CHECK(f1->aggregate.m2 == Approx(0.5));
  CHECK(f1->aggregate.intents == std::map<std::string, std::int64_t>{{"happy", 2}});
  auto f3 = store->GetFace("f3");
  CHECK(f3->aggregate.n == 1);
  CHECK(f3->aggregate.sum_quality == 2);
  CHECK(f3->aggregate.m2 == 0.0);
  CHECK(f3->aggregate.intents == std::map<std::string, std::int64_t>{{"sad", 1}});
  // An unaffected face keeps its row as it was.
  auto f2 = store->GetFace("f2");
  CHECK(f2->aggregate.n == 1);
  CHECK(f2->aggregate.intents == std::map<std::string, std::int64_t>{{"happy", 1}});

  // Aggregates equal a recomputation from the remaining rows, for every face.
  CHECK(RawInt(path,
               "SELECT count(*) FROM face_aggregates a WHERE a.n <> (SELECT count(*) FROM "
               "responses r WHERE r.face_id = a.face_id) OR a.sum_quality <> (SELECT "
               "COALESCE(SUM(quality), 0) FROM responses r WHERE r.face_id = a.face_id)") == 0);

  // Replays of the kept row in either case are duplicates; of the dropped one, a conflict.
  Response kept = MakeResponse("AAAAAAAA-2222-4333-8444-555555555555", "f1", "p1", 5);
  CHECK(store->InsertResponses({kept})->duplicates == 1);
  kept.id = "aaaaaaaa-2222-4333-8444-555555555555";
  CHECK(store->InsertResponses({kept})->duplicates == 1);
  Response dropped = MakeResponse("aaaaaaaa-2222-4333-8444-555555555555", "f1", "p1", 7, "sad");
  CHECK_FALSE(store->InsertResponses({dropped}));
}

TEST_CASE("storage: moments from the exact sums need no 64-bit product (issue 19)", "[storage]") {
  using smiled::server::storage::QualityAggregate;
  CHECK(QualityAggregate::MomentsFromSums(0, 0, 0) == std::pair<double, double>{0.0, 0.0});
  CHECK(QualityAggregate::MomentsFromSums(3, 6, 14) == std::pair<double, double>{2.0, 2.0});
  // 10^6 scores: half 10^6, half -10^6 (the storable bound). n SS = 10^24 overflows 64 bits;
  // the mean is 0 and m2 = sum of squared deviations = 10^6 x 10^12.
  const std::int64_t n = 1'000'000, q = 1'000'000;
  const auto [mean, m2] = QualityAggregate::MomentsFromSums(n, 0, n * q * q);
  CHECK(mean == 0.0);
  CHECK(m2 == 1e18);
  // All equal: m2 is exactly 0, never a tiny negative.
  CHECK(QualityAggregate::MomentsFromSums(n, n * 7, n * 49).second == 0.0);
}
