// The database's lineage id (migrations/0003_lineage.sql, Store::lineage()): made once per
// database, kept across restarts, different for another database, and added to a database
// of an earlier release when it is upgraded.
#include <sqlite3.h>
#include <unistd.h>

#include <cctype>
#include <filesystem>
#include <memory>
#include <string>

#include <catch2/catch.hpp>

#include "server/storage/store.h"

namespace fs = std::filesystem;
using namespace smiled::server::storage;

namespace {

struct ScratchDir {
  ScratchDir() {
    std::string tmpl = (fs::temp_directory_path() / "smiled-lineage-XXXXXX").string();
    REQUIRE(mkdtemp(tmpl.data()) != nullptr);
    path = tmpl;
  }
  ~ScratchDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  std::string path;
};

std::string LineageOf(const std::string& db) {
  StoreOptions o;
  o.path = db;
  o.synchronous = Synchronous::kNormal;
  auto store = Store::Open(o);
  REQUIRE(store);
  std::string out = (*store)->lineage();
  (*store)->Close();
  return out;
}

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

bool IsLowerHex(const std::string& s) {
  for (const char c : s) {
    if (!std::isxdigit(static_cast<unsigned char>(c)) ||
        std::isupper(static_cast<unsigned char>(c)))
      return false;
  }
  return true;
}

}  // namespace

TEST_CASE("lineage: made at creation, kept across opens, one per database", "[lineage]") {
  ScratchDir dir;
  const std::string a = LineageOf(dir.path + "/a.db");
  CHECK(a.size() == 32);
  CHECK(IsLowerHex(a));
  CHECK(LineageOf(dir.path + "/a.db") == a);  // a restart keeps it
  const std::string b = LineageOf(dir.path + "/b.db");
  CHECK(b.size() == 32);
  CHECK(b != a);
}

TEST_CASE("lineage: a database of an earlier release gets one when upgraded", "[lineage]") {
  ScratchDir dir;
  const std::string db = dir.path + "/old.db";
  const std::string first = LineageOf(db);
  // As schema 2 left it: no lineage row.
  RawExec(db, "DELETE FROM meta WHERE key = 'lineage'; PRAGMA user_version = 2;");
  const std::string upgraded = LineageOf(db);
  CHECK(upgraded.size() == 32);
  CHECK(IsLowerHex(upgraded));
  CHECK(upgraded != first);
  CHECK(LineageOf(db) == upgraded);
}
