#pragma once
// SQLite for the server: one connection, WAL, foreign keys, a busy timeout,
// synchronous=NORMAL (or FULL), prepared statements, migrations on open.
// A Database is used from one thread at a time (the server's writer thread
// owns its own; readers open their own).

#include <sqlite3.h>

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "common/status.h"
#include "server/storage/migrations.h"

namespace sonomap::storage {

struct DatabaseOptions {
  bool synchronous_full = false;  // FULL: durable across power loss; NORMAL: across crashes
  int busy_timeout_ms = 5000;
};

class Statement;

class Database {
 public:
  // Opens (creating if needed) and migrates `path`. A database from a newer
  // schema than `migrations` know is refused.
  static Result<std::unique_ptr<Database>> Open(const std::string& path, const DatabaseOptions& options = {},
                                                const std::vector<Migration>& migrations = EmbeddedMigrations());
  ~Database();
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  int schema_version() const { return schema_version_; }
  Status Exec(const std::string& sql);
  Result<Statement> Prepare(std::string_view sql);
  sqlite3* handle() { return db_; }
  std::string Error() const { return sqlite3_errmsg(db_); }

 private:
  Database(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  Status Migrate(const std::vector<Migration>& migrations);
  sqlite3* db_;
  std::string path_;
  int schema_version_ = 0;
};

// A prepared statement; bind with 1-based indexes; Step() returns true while
// there is a row.
class Statement {
 public:
  Statement(Statement&& o) noexcept : stmt_(o.stmt_), db_(o.db_) { o.stmt_ = nullptr; }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement& Bind(int i, int64_t v) { sqlite3_bind_int64(stmt_, i, v); return *this; }
  Statement& Bind(int i, double v) { sqlite3_bind_double(stmt_, i, v); return *this; }
  Statement& Bind(int i, std::string_view text) {
    sqlite3_bind_text(stmt_, i, text.data(), static_cast<int>(text.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Statement& BindBlob(int i, std::string_view bytes) {
    sqlite3_bind_blob(stmt_, i, bytes.data(), static_cast<int>(bytes.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Statement& BindNull(int i) { sqlite3_bind_null(stmt_, i); return *this; }
  Result<bool> Step();
  void Reset() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }
  int64_t Int(int col) const { return sqlite3_column_int64(stmt_, col); }
  double Double(int col) const { return sqlite3_column_double(stmt_, col); }
  bool IsNull(int col) const { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }
  std::string Text(int col) const;
  std::string Blob(int col) const;

 private:
  friend class Database;
  Statement(sqlite3_stmt* stmt, sqlite3* db) : stmt_(stmt), db_(db) {}
  sqlite3_stmt* stmt_;
  sqlite3* db_;
};

}  // namespace sonomap::storage
