// server/storage/migrations.h — schema versions of the smiled database.
//
// The schema is the numbered SQL files of migrations/ ("0001_init.sql", ...), embedded in
// the binary at build time (server/embedded_assets.h). File NNNN_*.sql takes the database
// from user_version NNNN-1 to NNNN; each is applied in its own transaction together with
// `PRAGMA user_version = NNNN` and `PRAGMA application_id = kApplicationId`, so a crash
// mid-migration leaves the previous version intact.
//
// Identity checks, run before anything is written to a file:
//   - a non-empty file that does not start with the SQLite header -> kDataLoss;
//   - a SQLite database whose application_id is not smiled's and which holds any schema
//     object (a foreign database) -> kDataLoss;
//   - user_version newer than the binary's latest migration -> kFailedPrecondition;
//   - PRAGMA quick_check not "ok" (when asked for) -> kDataLoss.
// Nothing in a refused file is modified.
//
// Thread-safety: free functions on a Connection the caller owns exclusively.
#ifndef SMILED_SERVER_STORAGE_MIGRATIONS_H_
#define SMILED_SERVER_STORAGE_MIGRATIONS_H_

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "server/storage/sqlite.h"
#include "smiled/status.h"

namespace smiled::server::storage {

// PRAGMA application_id of every smiled database: "SMLD" as a big-endian int32.
inline constexpr std::int32_t kApplicationId = 0x534d4c44;

struct Migration {
  std::int64_t version = 0;  // NNNN of the file name
  std::string name;          // "migrations/0001_init.sql"
  std::string_view sql;
};

// The embedded migrations in version order. kInternal if they are not numbered 1..N
// without gaps (a build error, caught by the tests).
Result<std::vector<Migration>> EmbeddedMigrations();

// The highest schema version this binary knows (N of EmbeddedMigrations()).
std::int64_t LatestSchemaVersion();

// Checks the first bytes of an existing file at `path`: OK if it is absent, empty or starts
// with "SQLite format 3\0"; kDataLoss otherwise; kUnavailable if it cannot be read.
Status CheckFileHeader(const std::string& path);

struct DatabaseState {
  bool fresh = false;  // empty database, nothing of anyone's in it
  std::int64_t user_version = 0;
};

// Reads application_id/user_version and refuses foreign or newer databases (see top).
Result<DatabaseState> CheckDatabaseIdentity(Connection& db, bool quick_check);

struct MigrationReport {
  std::int64_t from_version = 0;
  std::int64_t to_version = 0;
  std::vector<std::string> applied;  // names of the files applied, in order
};

// Applies every migration newer than the database's user_version, each in its own
// BEGIN IMMEDIATE transaction. The caller has run CheckDatabaseIdentity.
Result<MigrationReport> ApplyMigrations(Connection& db);

}  // namespace smiled::server::storage

#endif  // SMILED_SERVER_STORAGE_MIGRATIONS_H_
