// server/storage/sqlite.h — thin RAII wrappers over the SQLite3 C API, used only inside
// server/storage/. A Connection owns one sqlite3* and a cache of prepared statements;
// Statement owns one sqlite3_stmt*. Errors become smiled Status values (SqliteStatus).
//
// Thread-safety: a Connection (with its statements) is used by one thread at a time; the
// library is opened in multi-thread mode (SQLITE_OPEN_NOMUTEX). Callers serialise use.
#ifndef SMILED_SERVER_STORAGE_SQLITE_H_
#define SMILED_SERVER_STORAGE_SQLITE_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>

#include "smiled/status.h"

struct sqlite3;
struct sqlite3_stmt;

namespace smiled::server::storage {

// Maps a SQLite result code to smiled's vocabulary (one table, kSqliteCodes in sqlite.cpp):
//   FULL, IOERR*, READONLY*, CANTOPEN, BUSY, LOCKED, NOMEM, PROTOCOL,
//   INTERRUPT                                                         -> kUnavailable
//   CORRUPT, NOTADB                                                   -> kDataLoss
//   CONSTRAINT*                                                       -> kAlreadyExists
//   anything else (ABORT too)                                         -> kInternal
// The message is "<what>: <sqlite errmsg> (<extended code name>)".
Status SqliteStatus(int rc, std::string_view what, sqlite3* db = nullptr);

// True for the codes after which the enclosing transaction cannot be trusted any more
// (disk full, I/O error, read-only, busy, corrupt...): the writer aborts the whole group.
bool IsFatalSqliteCode(int rc);

// True for SQLITE_CONSTRAINT and its extended codes (a row the schema refuses).
bool IsSqliteConstraint(int rc);

class Connection;

// One prepared statement. Bind* are 1-based. Step() returns true while a row is
// available, false when done; errors are reported through Step's Result.
class Statement {
 public:
  Statement(sqlite3_stmt* stmt, sqlite3* db) : stmt_(stmt), db_(db) {}
  ~Statement();
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  Statement& Bind(int index, std::int64_t value);
  Statement& Bind(int index, int value) { return Bind(index, static_cast<std::int64_t>(value)); }
  Statement& Bind(int index, double value);
  Statement& Bind(int index, std::string_view text);  // copied (SQLITE_TRANSIENT)
  Statement& BindBlob(int index, std::string_view bytes);
  Statement& BindNull(int index);

  // Steps once: true = a row is ready, false = done. Errors: SqliteStatus(rc).
  Result<bool> Step();
  // Steps to completion (for INSERT/UPDATE/DELETE). Errors as Step.
  Status Run();
  // The raw SQLite code of the last failing Step/Run (SQLITE_OK if none).
  int last_rc() const { return last_rc_; }

  std::int64_t ColumnInt(int col) const;
  double ColumnDouble(int col) const;
  std::string ColumnText(int col) const;
  std::string ColumnBlob(int col) const;
  bool ColumnIsNull(int col) const;

  // Resets the statement and clears its bindings, ready for reuse.
  void Reset();

 private:
  sqlite3_stmt* stmt_;
  sqlite3* db_;
  int last_rc_ = 0;
};

// A statement borrowed from a Connection's cache; resets it when it goes out of scope.
class CachedStatement {
 public:
  explicit CachedStatement(Statement* stmt) : stmt_(stmt) {}
  ~CachedStatement() {
    if (stmt_ != nullptr) stmt_->Reset();
  }
  CachedStatement(CachedStatement&& other) noexcept : stmt_(other.stmt_) { other.stmt_ = nullptr; }
  CachedStatement(const CachedStatement&) = delete;
  CachedStatement& operator=(const CachedStatement&) = delete;
  CachedStatement& operator=(CachedStatement&&) = delete;
  Statement* operator->() const { return stmt_; }
  Statement& operator*() const { return *stmt_; }

 private:
  Statement* stmt_;
};

class Connection {
 public:
  // Opens `path` with `flags` (SQLITE_OPEN_* bits; NOMUTEX and EXRESCODE are added).
  static Result<std::unique_ptr<Connection>> Open(const std::string& path, int flags);
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  // Runs one or more SQL statements without results (schema, PRAGMA, BEGIN/COMMIT).
  Status Exec(std::string_view sql);
  // Runs `sql` (no parameters) and returns the first column of its first row as text,
  // or nullopt when there is no row.
  Result<std::optional<std::string>> QueryText(std::string_view sql);
  // As QueryText, for an integer.
  Result<std::int64_t> QueryInt(std::string_view sql);

  // A prepared statement for `sql`, compiled once per connection and cached.
  Result<CachedStatement> Prepare(std::string_view sql);

  std::int64_t changes() const;
  bool in_transaction() const;  // !sqlite3_get_autocommit
  bool read_only() const;       // the main database was opened read-only
  sqlite3* raw() const { return db_; }
  const std::string& path() const { return path_; }

 private:
  Connection(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  sqlite3* db_;
  std::string path_;
  std::unordered_map<std::string, std::unique_ptr<Statement>> cache_;
};

}  // namespace smiled::server::storage

#endif  // SMILED_SERVER_STORAGE_SQLITE_H_
