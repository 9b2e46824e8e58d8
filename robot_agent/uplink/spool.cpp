#include "robot_agent/uplink/spool.h"

namespace sonomap::uplink {
namespace {

// A statement finalised on scope exit.
struct Stmt {
  sqlite3_stmt* s = nullptr;
  ~Stmt() { sqlite3_finalize(s); }
};

}  // namespace

Result<std::unique_ptr<Spool>> Spool::Open(const std::string& path) {
  sqlite3* raw = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &raw, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr);
  std::unique_ptr<Spool> spool(new Spool(raw, path));
  if (rc != SQLITE_OK) return Status::Error(path + ": cannot open the spool: " + sqlite3_errstr(rc));
  sqlite3_busy_timeout(raw, 5000);
  // synchronous=NORMAL in WAL: a frame survives the agent crashing (the OS
  // keeps the WAL); FULL would also survive power loss, at a price per frame.
  SONOMAP_RETURN_IF_ERROR(spool->Exec(
      "PRAGMA journal_mode=WAL; PRAGMA synchronous=NORMAL;"
      "CREATE TABLE IF NOT EXISTS state (key TEXT PRIMARY KEY, value BLOB NOT NULL);"
      "CREATE TABLE IF NOT EXISTS frames (seq INTEGER PRIMARY KEY, frame BLOB NOT NULL);"));
  return spool;
}

Spool::~Spool() { sqlite3_close(db_); }

Status Spool::Exec(const std::string& sql) {
  char* error = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &error) != SQLITE_OK) {
    const std::string message = error ? error : sqlite3_errmsg(db_);
    sqlite3_free(error);
    return Status::Error(path_ + ": " + message);
  }
  return OkStatus();
}

Status Spool::Set(const std::string& key, const std::string& value) {
  Stmt st;
  sqlite3_prepare_v2(db_, "INSERT OR REPLACE INTO state (key, value) VALUES (?, ?)", -1, &st.s, nullptr);
  sqlite3_bind_text(st.s, 1, key.data(), static_cast<int>(key.size()), SQLITE_TRANSIENT);
  sqlite3_bind_blob(st.s, 2, value.data(), static_cast<int>(value.size()), SQLITE_TRANSIENT);
  if (sqlite3_step(st.s) != SQLITE_DONE) return Status::Error(path_ + ": " + sqlite3_errmsg(db_));
  return OkStatus();
}

std::optional<std::string> Spool::Get(const std::string& key) {
  Stmt st;
  sqlite3_prepare_v2(db_, "SELECT value FROM state WHERE key = ?", -1, &st.s, nullptr);
  sqlite3_bind_text(st.s, 1, key.data(), static_cast<int>(key.size()), SQLITE_TRANSIENT);
  if (sqlite3_step(st.s) != SQLITE_ROW) return std::nullopt;
  const void* p = sqlite3_column_blob(st.s, 0);
  return std::string(static_cast<const char*>(p), static_cast<size_t>(sqlite3_column_bytes(st.s, 0)));
}

Status Spool::Append(uint64_t seq, const std::string& frame) {
  Stmt st;
  sqlite3_prepare_v2(db_, "INSERT OR IGNORE INTO frames (seq, frame) VALUES (?, ?)", -1, &st.s, nullptr);
  sqlite3_bind_int64(st.s, 1, static_cast<int64_t>(seq));
  sqlite3_bind_blob(st.s, 2, frame.data(), static_cast<int>(frame.size()), SQLITE_TRANSIENT);
  if (sqlite3_step(st.s) != SQLITE_DONE) return Status::Error(path_ + ": " + sqlite3_errmsg(db_));
  // The highest seq ever spooled, kept apart from the frames (which are deleted when acked).
  Stmt last;
  sqlite3_prepare_v2(db_, "INSERT INTO state (key, value) VALUES ('last_seq', ?) ON CONFLICT(key) DO UPDATE SET "
                          "value = MAX(CAST(value AS INTEGER), excluded.value)", -1, &last.s, nullptr);
  sqlite3_bind_int64(last.s, 1, static_cast<int64_t>(seq));
  if (sqlite3_step(last.s) != SQLITE_DONE) return Status::Error(path_ + ": " + sqlite3_errmsg(db_));
  return OkStatus();
}

Status Spool::AckUpTo(uint64_t seq) {
  Stmt st;
  sqlite3_prepare_v2(db_, "DELETE FROM frames WHERE seq <= ?", -1, &st.s, nullptr);
  sqlite3_bind_int64(st.s, 1, static_cast<int64_t>(seq));
  if (sqlite3_step(st.s) != SQLITE_DONE) return Status::Error(path_ + ": " + sqlite3_errmsg(db_));
  return OkStatus();
}

Result<std::vector<std::pair<uint64_t, std::string>>> Spool::After(uint64_t after, size_t limit) {
  Stmt st;
  sqlite3_prepare_v2(db_, "SELECT seq, frame FROM frames WHERE seq > ? ORDER BY seq LIMIT ?", -1, &st.s, nullptr);
  sqlite3_bind_int64(st.s, 1, static_cast<int64_t>(after));
  sqlite3_bind_int64(st.s, 2, static_cast<int64_t>(limit));
  std::vector<std::pair<uint64_t, std::string>> out;
  int rc;
  while ((rc = sqlite3_step(st.s)) == SQLITE_ROW) {
    const void* p = sqlite3_column_blob(st.s, 1);
    out.emplace_back(static_cast<uint64_t>(sqlite3_column_int64(st.s, 0)),
                     std::string(static_cast<const char*>(p), static_cast<size_t>(sqlite3_column_bytes(st.s, 1))));
  }
  if (rc != SQLITE_DONE) return Status::Error(path_ + ": " + sqlite3_errmsg(db_));
  return out;
}

Result<uint64_t> Spool::Pending() {
  Stmt st;
  sqlite3_prepare_v2(db_, "SELECT COUNT(*) FROM frames", -1, &st.s, nullptr);
  if (sqlite3_step(st.s) != SQLITE_ROW) return Status::Error(path_ + ": " + sqlite3_errmsg(db_));
  return static_cast<uint64_t>(sqlite3_column_int64(st.s, 0));
}

Result<uint64_t> Spool::LastSeq() {
  const auto v = Get("last_seq");
  return v ? static_cast<uint64_t>(std::stoull(*v)) : 0;
}

Status Spool::Clear() { return Exec("DELETE FROM frames; DELETE FROM state;"); }

}  // namespace sonomap::uplink
