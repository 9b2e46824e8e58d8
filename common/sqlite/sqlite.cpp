#include "common/sqlite/sqlite.h"

#include <thread>

namespace sonomap::sqlite {

sqlite3* Connection::OpenRaw(const std::string& path, Status& status) {
  sqlite3* raw = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &raw, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr);
  if (rc != SQLITE_OK)
    status = Status::Error(path + ": cannot open the database: " + (raw ? sqlite3_errmsg(raw) : sqlite3_errstr(rc)));
  return raw;
}

// While another connection holds the write lock, try again every 0.5 ms
// until the timeout. sqlite3_busy_timeout backs off to 100 ms between
// tries, and a lock has no queue: a connection that commits again at once
// (the mapping feed stores a transaction per session, hundreds in a row)
// took it back each time while the frame writer slept, whose acks then
// waited for the whole run and the rest of its last sleep.
int Connection::WaitWhileBusy(void* connection, int attempts) {
  auto& c = *static_cast<Connection*>(connection);
  const auto now = std::chrono::steady_clock::now();
  if (attempts == 0) c.busy_since_ = now;
  if (now - c.busy_since_ >= std::chrono::milliseconds(c.busy_timeout_ms_)) return 0;  // SQLITE_BUSY for the caller
  std::this_thread::sleep_for(std::chrono::microseconds(500));
  return 1;
}

Status Connection::Configure(Connection& c, const Options& options) {
  c.busy_timeout_ms_ = options.busy_timeout_ms;
  sqlite3_busy_handler(c.db_, &Connection::WaitWhileBusy, &c);
  // A new database's page size (an existing one keeps its own): frames of
  // about 3 KB fit a 16 KiB page five at a time, where a 4 KiB page spills
  // each to an overflow page of its own (a WITHOUT ROWID row keeps at most
  // about a quarter of a page in place): 6.9 KB stored a frame at 4 KiB,
  // 3.3 KB at 16 KiB, and no less at 64 KiB (the b-tree's own fill).
  SONOMAP_RETURN_IF_ERROR(c.Exec("PRAGMA page_size=16384"));
  // A new database gives back the pages its deleted rows leave (the
  // retention's archived frames) when asked (PRAGMA incremental_vacuum),
  // a few at a time, without stopping the writer; an existing one keeps its
  // mode (it changes only with a VACUUM) and reuses the free pages instead.
  SONOMAP_RETURN_IF_ERROR(c.Exec("PRAGMA auto_vacuum=INCREMENTAL"));
  SONOMAP_RETURN_IF_ERROR(c.Exec("PRAGMA journal_mode=WAL"));
  // Checkpoint at 4 MiB of WAL, as SQLite's default of 1000 pages did at 4 KiB.
  SONOMAP_RETURN_IF_ERROR(c.Exec("PRAGMA wal_autocheckpoint=256"));
  // A WAL that a burst (or a long read holding back the checkpoint) grew
  // is cut back to 16 MiB when it is next reset, not kept at its largest.
  SONOMAP_RETURN_IF_ERROR(c.Exec("PRAGMA journal_size_limit=16777216"));
  SONOMAP_RETURN_IF_ERROR(c.Exec(options.synchronous_full ? "PRAGMA synchronous=FULL" : "PRAGMA synchronous=NORMAL"));
  return c.Exec("PRAGMA foreign_keys=ON");
}

Result<std::unique_ptr<Connection>> Connection::Open(const std::string& path, const Options& options) {
  Status status;
  sqlite3* raw = OpenRaw(path, status);
  std::unique_ptr<Connection> c(new Connection(raw, path));
  SONOMAP_RETURN_IF_ERROR(status);
  SONOMAP_RETURN_IF_ERROR(Configure(*c, options));
  return c;
}

Connection::~Connection() { sqlite3_close(db_); }

Status Connection::Exec(const std::string& sql) {
  char* error = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &error) != SQLITE_OK) {
    std::string message = error ? error : Error();
    sqlite3_free(error);
    return Status::Error(path_ + ": " + message);
  }
  return OkStatus();
}

Result<Statement> Connection::Prepare(std::string_view sql) {
  sqlite3_stmt* stmt = nullptr;
  if (sqlite3_prepare_v2(db_, sql.data(), static_cast<int>(sql.size()), &stmt, nullptr) != SQLITE_OK)
    return Status::Error(path_ + ": cannot prepare \"" + std::string(sql) + "\": " + Error());
  return Statement(stmt, db_);
}

Result<bool> Statement::Step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  return Status::Error(std::string(sqlite3_errmsg(db_)) + " (in: " + sqlite3_sql(stmt_) + ")");
}

std::string Statement::Text(int col) const {
  const auto* p = sqlite3_column_text(stmt_, col);
  return p ? std::string(reinterpret_cast<const char*>(p), static_cast<size_t>(sqlite3_column_bytes(stmt_, col))) : "";
}

std::string Statement::Blob(int col) const {
  const void* p = sqlite3_column_blob(stmt_, col);
  return p ? std::string(static_cast<const char*>(p), static_cast<size_t>(sqlite3_column_bytes(stmt_, col))) : "";
}

}  // namespace sonomap::sqlite
