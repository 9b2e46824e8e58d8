#include "robot_agent/uplink/spool.h"

#include <charconv>

namespace sonomap::uplink {
namespace {

// A statement finalised on scope exit.
struct Stmt {
  sqlite3_stmt* s = nullptr;
  ~Stmt() { sqlite3_finalize(s); }
};

// Prepares `sql` into `st`; a spool that is not Sonomap's (or is corrupt)
// fails here with SQLite's reason, never later as a missing row.
Status Prepare(sqlite3* db, const std::string& path, const char* sql, Stmt& st) {
  if (sqlite3_prepare_v2(db, sql, -1, &st.s, nullptr) != SQLITE_OK)
    return Status::Error(path + ": not a usable spool: " + sqlite3_errmsg(db));
  return OkStatus();
}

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
  SONOMAP_RETURN_IF_ERROR(Prepare(db_, path_, "INSERT OR REPLACE INTO state (key, value) VALUES (?, ?)", st));
  sqlite3_bind_text(st.s, 1, key.data(), static_cast<int>(key.size()), SQLITE_TRANSIENT);
  sqlite3_bind_blob(st.s, 2, value.data(), static_cast<int>(value.size()), SQLITE_TRANSIENT);
  if (sqlite3_step(st.s) != SQLITE_DONE) return Status::Error(path_ + ": " + sqlite3_errmsg(db_));
  return OkStatus();
}

Result<std::optional<std::string>> Spool::Get(const std::string& key) {
  Stmt st;
  SONOMAP_RETURN_IF_ERROR(Prepare(db_, path_, "SELECT value FROM state WHERE key = ?", st));
  sqlite3_bind_text(st.s, 1, key.data(), static_cast<int>(key.size()), SQLITE_TRANSIENT);
  const int rc = sqlite3_step(st.s);
  if (rc == SQLITE_DONE) return std::optional<std::string>();
  if (rc != SQLITE_ROW) return Status::Error(path_ + ": " + sqlite3_errmsg(db_));
  const void* p = sqlite3_column_blob(st.s, 0);
  return std::optional<std::string>(
      std::string(static_cast<const char*>(p), static_cast<size_t>(sqlite3_column_bytes(st.s, 0))));
}

Result<uint64_t> Spool::GetNumber(const std::string& key) {
  auto v = Get(key);
  if (!v.ok()) return v.status();
  if (!*v) return uint64_t{0};
  uint64_t n = 0;
  const std::string& text = **v;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), n);
  if (ec != std::errc() || end != text.data() + text.size())
    return Status::Error(path_ + ": corrupt spool: " + key + " is \"" + text.substr(0, 40) + "\", not a number");
  return n;
}

Status Spool::Append(uint64_t seq, const std::string& frame) {
  Stmt st;
  SONOMAP_RETURN_IF_ERROR(Prepare(db_, path_, "INSERT OR IGNORE INTO frames (seq, frame) VALUES (?, ?)", st));
  sqlite3_bind_int64(st.s, 1, static_cast<int64_t>(seq));
  sqlite3_bind_blob(st.s, 2, frame.data(), static_cast<int>(frame.size()), SQLITE_TRANSIENT);
  if (sqlite3_step(st.s) != SQLITE_DONE) return Status::Error(path_ + ": " + sqlite3_errmsg(db_));
  // The highest seq ever spooled, kept apart from the frames (which are deleted when acked).
  Stmt last;
  SONOMAP_RETURN_IF_ERROR(Prepare(db_, path_,
                                  "INSERT INTO state (key, value) VALUES ('last_seq', ?) ON CONFLICT(key) DO UPDATE SET "
                                  "value = MAX(CAST(value AS INTEGER), excluded.value)", last));
  sqlite3_bind_int64(last.s, 1, static_cast<int64_t>(seq));
  if (sqlite3_step(last.s) != SQLITE_DONE) return Status::Error(path_ + ": " + sqlite3_errmsg(db_));
  return OkStatus();
}

Status Spool::AckUpTo(uint64_t seq) {
  Stmt st;
  SONOMAP_RETURN_IF_ERROR(Prepare(db_, path_, "DELETE FROM frames WHERE seq <= ?", st));
  sqlite3_bind_int64(st.s, 1, static_cast<int64_t>(seq));
  if (sqlite3_step(st.s) != SQLITE_DONE) return Status::Error(path_ + ": " + sqlite3_errmsg(db_));
  return OkStatus();
}

Result<std::vector<std::pair<uint64_t, std::string>>> Spool::After(uint64_t after, size_t limit) {
  Stmt st;
  SONOMAP_RETURN_IF_ERROR(Prepare(db_, path_, "SELECT seq, frame FROM frames WHERE seq > ? ORDER BY seq LIMIT ?", st));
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

Result<uint64_t> Spool::LastSeq() { return GetNumber("last_seq"); }

Status Spool::Clear() { return Exec("DELETE FROM frames; DELETE FROM state;"); }

}  // namespace sonomap::uplink
