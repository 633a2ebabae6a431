#include "server/storage/sqlite.h"

#include <sqlite3.h>

#include <fmt/format.h>

namespace smiled::server::storage {

namespace {

std::string_view ErrorName(int rc) {
  const char* s = sqlite3_errstr(rc);
  return s != nullptr ? std::string_view(s) : std::string_view("unknown error");
}

}  // namespace

namespace {

// The one table from SQLite primary result codes to smiled's vocabulary (sqlite.h).
struct SqliteCodeRow {
  int code;
  StatusCode status;
  bool fatal;  // the enclosing transaction cannot be trusted any more
};
constexpr SqliteCodeRow kSqliteCodes[] = {
    {SQLITE_FULL, StatusCode::kUnavailable, true},
    {SQLITE_IOERR, StatusCode::kUnavailable, true},
    {SQLITE_READONLY, StatusCode::kUnavailable, true},
    {SQLITE_CANTOPEN, StatusCode::kUnavailable, true},
    {SQLITE_BUSY, StatusCode::kUnavailable, true},
    {SQLITE_LOCKED, StatusCode::kUnavailable, true},
    {SQLITE_NOMEM, StatusCode::kUnavailable, true},
    {SQLITE_PROTOCOL, StatusCode::kUnavailable, true},
    {SQLITE_INTERRUPT, StatusCode::kUnavailable, true},
    {SQLITE_CORRUPT, StatusCode::kDataLoss, true},
    {SQLITE_NOTADB, StatusCode::kDataLoss, true},
    {SQLITE_ABORT, StatusCode::kInternal, true},
    {SQLITE_CONSTRAINT, StatusCode::kAlreadyExists, false},
};

const SqliteCodeRow* FindCode(int rc) {
  for (const SqliteCodeRow& row : kSqliteCodes) {
    if (row.code == (rc & 0xff)) return &row;
  }
  return nullptr;
}

}  // namespace

bool IsFatalSqliteCode(int rc) {
  const SqliteCodeRow* row = FindCode(rc);
  return row != nullptr && row->fatal;
}

bool IsSqliteConstraint(int rc) { return (rc & 0xff) == SQLITE_CONSTRAINT; }

Status SqliteStatus(int rc, std::string_view what, sqlite3* db) {
  const SqliteCodeRow* row = FindCode(rc);
  const StatusCode code = row != nullptr ? row->status : StatusCode::kInternal;
  if ((rc & 0xff) == SQLITE_FULL) {
    return Status(code, fmt::format("{}: database or disk is full (sqlite code {})", what, rc));
  }
  std::string detail;
  if (db != nullptr && sqlite3_errcode(db) == rc) {
    detail = sqlite3_errmsg(db);
  } else {
    detail = std::string(ErrorName(rc));
  }
  return Status(code, fmt::format("{}: {} (sqlite code {})", what, detail, rc));
}

// --- Statement -----------------------------------------------------------------------

Statement::~Statement() { sqlite3_finalize(stmt_); }

Statement& Statement::Bind(int index, std::int64_t value) {
  sqlite3_bind_int64(stmt_, index, value);
  return *this;
}

Statement& Statement::Bind(int index, double value) {
  sqlite3_bind_double(stmt_, index, value);
  return *this;
}

Statement& Statement::Bind(int index, std::string_view text) {
  sqlite3_bind_text64(stmt_, index, text.data(), text.size(), SQLITE_TRANSIENT, SQLITE_UTF8);
  return *this;
}

Statement& Statement::BindBlob(int index, std::string_view bytes) {
  // A zero-length blob must still be a blob, not NULL: pass a non-null pointer.
  static const char kEmpty = 0;
  sqlite3_bind_blob64(stmt_, index, bytes.empty() ? &kEmpty : bytes.data(), bytes.size(),
                      SQLITE_TRANSIENT);
  return *this;
}

Statement& Statement::BindNull(int index) {
  sqlite3_bind_null(stmt_, index);
  return *this;
}

Result<bool> Statement::Step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  last_rc_ = rc;
  return Unexpected(SqliteStatus(rc, "sqlite step", db_));
}

Status Statement::Run() {
  for (;;) {
    auto row = Step();
    if (!row) return row.error();
    if (!*row) return Status::Ok();
  }
}

std::int64_t Statement::ColumnInt(int col) const { return sqlite3_column_int64(stmt_, col); }

double Statement::ColumnDouble(int col) const { return sqlite3_column_double(stmt_, col); }

std::string Statement::ColumnText(int col) const {
  const auto* p = sqlite3_column_text(stmt_, col);
  const int n = sqlite3_column_bytes(stmt_, col);
  if (p == nullptr) return {};
  return std::string(reinterpret_cast<const char*>(p), static_cast<std::size_t>(n));
}

std::string Statement::ColumnBlob(int col) const {
  const void* p = sqlite3_column_blob(stmt_, col);
  const int n = sqlite3_column_bytes(stmt_, col);
  if (p == nullptr) return {};
  return std::string(static_cast<const char*>(p), static_cast<std::size_t>(n));
}

bool Statement::ColumnIsNull(int col) const {
  return sqlite3_column_type(stmt_, col) == SQLITE_NULL;
}

void Statement::Reset() {
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
  last_rc_ = SQLITE_OK;
}

// --- Connection ----------------------------------------------------------------------

Result<std::unique_ptr<Connection>> Connection::Open(const std::string& path, int flags) {
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &db,
                                 flags | SQLITE_OPEN_NOMUTEX | SQLITE_OPEN_EXRESCODE, nullptr);
  if (rc != SQLITE_OK) {
    Status st = SqliteStatus(rc, fmt::format("cannot open database '{}'", path), db);
    sqlite3_close_v2(db);
    return Unexpected(std::move(st));
  }
  sqlite3_extended_result_codes(db, 1);
  return std::unique_ptr<Connection>(new Connection(db, path));
}

Connection::~Connection() {
  cache_.clear();  // finalize statements before closing
  sqlite3_close_v2(db_);
}

Status Connection::Exec(std::string_view sql) {
  std::string copy(sql);
  char* err = nullptr;
  const int rc = sqlite3_exec(db_, copy.c_str(), nullptr, nullptr, &err);
  if (rc != SQLITE_OK) {
    std::string what = fmt::format("'{}'", copy.size() > 60 ? copy.substr(0, 60) + "..." : copy);
    sqlite3_free(err);
    return SqliteStatus(rc, what, db_);
  }
  return Status::Ok();
}

Result<std::optional<std::string>> Connection::QueryText(std::string_view sql) {
  auto stmt = Prepare(sql);
  if (!stmt) return Unexpected(stmt.error());
  auto row = (*stmt)->Step();
  if (!row) return Unexpected(row.error());
  if (!*row) return std::optional<std::string>{};
  return std::optional<std::string>((*stmt)->ColumnText(0));
}

Result<std::int64_t> Connection::QueryInt(std::string_view sql) {
  auto stmt = Prepare(sql);
  if (!stmt) return Unexpected(stmt.error());
  auto row = (*stmt)->Step();
  if (!row) return Unexpected(row.error());
  if (!*row) return Unexpected(Status::Internal(fmt::format("'{}' returned no row", sql)));
  return (*stmt)->ColumnInt(0);
}

Result<CachedStatement> Connection::Prepare(std::string_view sql) {
  std::string key(sql);
  auto it = cache_.find(key);
  if (it == cache_.end()) {
    sqlite3_stmt* raw_stmt = nullptr;
    const int rc = sqlite3_prepare_v3(db_, key.c_str(), static_cast<int>(key.size()),
                                      SQLITE_PREPARE_PERSISTENT, &raw_stmt, nullptr);
    if (rc != SQLITE_OK) {
      return Unexpected(SqliteStatus(rc, fmt::format("cannot prepare '{}'", key), db_));
    }
    it = cache_.emplace(std::move(key), std::make_unique<Statement>(raw_stmt, db_)).first;
  }
  return CachedStatement(it->second.get());
}

std::int64_t Connection::changes() const { return sqlite3_changes64(db_); }

bool Connection::in_transaction() const { return sqlite3_get_autocommit(db_) == 0; }

bool Connection::read_only() const { return sqlite3_db_readonly(db_, "main") == 1; }

}  // namespace smiled::server::storage
