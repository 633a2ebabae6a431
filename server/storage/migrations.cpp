#include "server/storage/migrations.h"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <fstream>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "server/embedded_assets.h"

namespace smiled::server::storage {

namespace {

constexpr std::string_view kMigrationPrefix = "migrations/";
constexpr std::string_view kSqliteMagic{"SQLite format 3\0", 16};

// "migrations/0012_add_x.sql" -> 12, or -1 if the name is not NNNN_*.sql.
std::int64_t VersionOf(std::string_view name) {
  std::string_view base = name.substr(kMigrationPrefix.size());
  if (base.size() < 5 || !base.ends_with(".sql")) return -1;
  std::int64_t v = 0;
  std::size_t i = 0;
  while (i < base.size() && base[i] >= '0' && base[i] <= '9') {
    v = v * 10 + (base[i] - '0');
    ++i;
    if (v > 1'000'000) return -1;
  }
  if (i == 0) return -1;
  return v;
}

}  // namespace

Result<std::vector<Migration>> EmbeddedMigrations() {
  std::vector<Migration> out;
  for (const auto& asset : EmbeddedAssets()) {
    if (!asset.name.starts_with(kMigrationPrefix)) continue;
    const std::int64_t v = VersionOf(asset.name);
    if (v < 0) {
      return Unexpected(Status::Internal(
          fmt::format("embedded migration '{}' is not named NNNN_name.sql", asset.name)));
    }
    out.push_back(Migration{v, std::string(asset.name), asset.bytes});
  }
  std::sort(out.begin(), out.end(),
            [](const Migration& a, const Migration& b) { return a.version < b.version; });
  for (std::size_t i = 0; i < out.size(); ++i) {
    if (out[i].version != static_cast<std::int64_t>(i) + 1) {
      return Unexpected(Status::Internal(
          fmt::format("embedded migrations are not numbered 1..N: '{}' is at position {}",
                      out[i].name, i + 1)));
    }
  }
  if (out.empty()) return Unexpected(Status::Internal("no migrations embedded in this binary"));
  return out;
}

std::int64_t LatestSchemaVersion() {
  auto m = EmbeddedMigrations();
  return m ? static_cast<std::int64_t>(m->size()) : 0;
}

Status CheckFileHeader(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  // Absent: it will be created. Present but unreadable: sqlite3_open reports it precisely.
  if (!in) return Status::Ok();
  char buf[100] = {};
  in.read(buf, sizeof buf);
  const auto got = static_cast<std::size_t>(in.gcount());
  if (got == 0) return Status::Ok();  // an empty file is an empty database
  if (got < kSqliteMagic.size() || std::string_view(buf, kSqliteMagic.size()) != kSqliteMagic) {
    return Status::DataLoss(fmt::format(
        "'{}' is not a SQLite database (its first bytes are not the SQLite header); smiled "
        "refuses to open it and has not modified it",
        path));
  }
  if (got < sizeof buf) {
    return Status::DataLoss(fmt::format(
        "'{}' is truncated: shorter than a SQLite header (100 bytes); smiled refuses to open "
        "it and has not modified it",
        path));
  }
  return Status::Ok();
}

Result<DatabaseState> CheckDatabaseIdentity(Connection& db, bool quick_check) {
  // Reading the schema forces SQLite to validate the header: NOTADB / CORRUPT surface here.
  auto objects = db.QueryInt("SELECT count(*) FROM sqlite_schema");
  if (!objects) {
    if (objects.error().code() == StatusCode::kDataLoss) {
      return Unexpected(Status::DataLoss(
          fmt::format("'{}' cannot be read as a SQLite database ({}); smiled refuses to open "
                      "it and has not modified it",
                      db.path(), objects.error().message())));
    }
    return Unexpected(
        Status(objects.error().code(),
               fmt::format("cannot read database '{}': {}", db.path(), objects.error().message())));
  }
  auto app_id = db.QueryInt("PRAGMA application_id");
  if (!app_id) return Unexpected(app_id.error());
  auto user_version = db.QueryInt("PRAGMA user_version");
  if (!user_version) return Unexpected(user_version.error());

  DatabaseState state;
  state.user_version = *user_version;
  if (*app_id == 0 && *objects == 0 && *user_version == 0) {
    state.fresh = true;
    return state;
  }
  if (*app_id != kApplicationId) {
    return Unexpected(Status::DataLoss(fmt::format(
        "'{}' is a SQLite database of another application (application_id {:#x}, {} schema "
        "objects, user_version {}), not a smiled database; smiled refuses to open it and has "
        "not modified it",
        db.path(), static_cast<std::uint32_t>(*app_id), *objects, *user_version)));
  }
  const std::int64_t latest = LatestSchemaVersion();
  if (*user_version > latest) {
    return Unexpected(Status::FailedPrecondition(fmt::format(
        "'{}' has schema version {}, newer than this smiled binary knows ({}): it was written "
        "by a newer smiled; upgrade smiled (the file has not been modified)",
        db.path(), *user_version, latest)));
  }
  if (*user_version < 1) {
    return Unexpected(Status::DataLoss(fmt::format(
        "'{}' carries smiled's application_id but no schema version; refusing to open it",
        db.path())));
  }
  if (quick_check) {
    auto stmt = db.Prepare("PRAGMA quick_check");
    if (!stmt) return Unexpected(stmt.error());
    std::vector<std::string> problems;
    for (;;) {
      auto row = (*stmt)->Step();
      if (!row) {
        return Unexpected(Status::DataLoss(
            fmt::format("'{}' failed its integrity check: {}", db.path(), row.error().message())));
      }
      if (!*row) break;
      std::string line = (*stmt)->ColumnText(0);
      if (line != "ok" && problems.size() < 5) problems.push_back(std::move(line));
    }
    if (!problems.empty()) {
      return Unexpected(Status::DataLoss(
          fmt::format("'{}' is corrupt (PRAGMA quick_check: {}); smiled refuses to open it",
                      db.path(), fmt::join(problems, "; "))));
    }
  }
  return state;
}

Result<MigrationReport> ApplyMigrations(Connection& db) {
  auto migrations = EmbeddedMigrations();
  if (!migrations) return Unexpected(migrations.error());
  auto current = db.QueryInt("PRAGMA user_version");
  if (!current) return Unexpected(current.error());
  MigrationReport report;
  report.from_version = *current;
  report.to_version = *current;
  for (const Migration& m : *migrations) {
    if (m.version <= *current) continue;
    if (Status st = db.Exec("BEGIN IMMEDIATE"); !st.ok()) return Unexpected(st);
    Status st = db.Exec(m.sql);
    if (st.ok()) {
      st = db.Exec(fmt::format("PRAGMA application_id = {}; PRAGMA user_version = {};",
                               kApplicationId, m.version));
    }
    if (st.ok()) st = db.Exec("COMMIT");
    if (!st.ok()) {
      if (db.in_transaction()) (void)db.Exec("ROLLBACK");
      return Unexpected(Status(st.code(), fmt::format("migration '{}' failed and was rolled "
                                                      "back: {}",
                                                      m.name, st.message())));
    }
    report.to_version = m.version;
    report.applied.push_back(m.name);
  }
  return report;
}

}  // namespace smiled::server::storage
