#pragma once
// The one SQLite wrapper of Sonomap, for the server's storage and the agent's
// spool alike: a connection in WAL mode with a busy timeout (a try every
// 0.5 ms, not SQLite's backoff: sqlite.cpp) and a chosen
// durability, prepared statements with 1-based binds, and every failure a
// returned error that names the file. A Connection is used from one thread
// at a time.

#include <sqlite3.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "common/status.h"

namespace sonomap::sqlite {

struct Options {
  bool synchronous_full = false;  // FULL: durable across power loss; NORMAL (with WAL): across crashes
  int busy_timeout_ms = 5000;
};

class Statement;

class Connection {
 public:
  // Opens (creating if needed) `path`, sets WAL, the durability and foreign keys.
  static Result<std::unique_ptr<Connection>> Open(const std::string& path, const Options& options = {});
  virtual ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  Status Exec(const std::string& sql);
  Result<Statement> Prepare(std::string_view sql);
  sqlite3* handle() { return db_; }
  const std::string& path() const { return path_; }
  std::string Error() const { return sqlite3_errmsg(db_); }
  int64_t LastInsertRowId() { return sqlite3_last_insert_rowid(db_); }
  int Changes() { return sqlite3_changes(db_); }

 protected:
  Connection(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  // Opens and configures `raw` into `out`'s connection (for subclasses).
  static Status Configure(Connection& c, const Options& options);
  static sqlite3* OpenRaw(const std::string& path, Status& status);

 private:
  // SQLite's busy handler for this connection (Configure): see sqlite.cpp.
  static int WaitWhileBusy(void* connection, int attempts);

  sqlite3* db_;
  std::string path_;
  int busy_timeout_ms_ = 0;
  std::chrono::steady_clock::time_point busy_since_;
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
  friend class Connection;
  Statement(sqlite3_stmt* stmt, sqlite3* db) : stmt_(stmt), db_(db) {}
  sqlite3_stmt* stmt_;
  sqlite3* db_;
};

}  // namespace sonomap::sqlite
