#include "server/storage/database.h"

#include "common/time.h"

namespace sonomap::storage {

Result<std::unique_ptr<Database>> Database::Open(const std::string& path, const DatabaseOptions& options,
                                                 const std::vector<Migration>& migrations) {
  sqlite3* raw = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &raw, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr);
  std::unique_ptr<Database> db(new Database(raw, path));
  if (rc != SQLITE_OK) return Status::Error(path + ": cannot open the database: " + (raw ? db->Error() : sqlite3_errstr(rc)));
  sqlite3_busy_timeout(raw, options.busy_timeout_ms);
  SONOMAP_RETURN_IF_ERROR(db->Exec("PRAGMA journal_mode=WAL"));
  SONOMAP_RETURN_IF_ERROR(db->Exec(options.synchronous_full ? "PRAGMA synchronous=FULL" : "PRAGMA synchronous=NORMAL"));
  SONOMAP_RETURN_IF_ERROR(db->Exec("PRAGMA foreign_keys=ON"));
  SONOMAP_RETURN_IF_ERROR(db->Migrate(migrations));
  return db;
}

Database::~Database() { sqlite3_close(db_); }

Status Database::Exec(const std::string& sql) {
  char* error = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &error) != SQLITE_OK) {
    std::string message = error ? error : Error();
    sqlite3_free(error);
    return Status::Error(path_ + ": " + message);
  }
  return OkStatus();
}

Result<Statement> Database::Prepare(std::string_view sql) {
  sqlite3_stmt* stmt = nullptr;
  if (sqlite3_prepare_v2(db_, sql.data(), static_cast<int>(sql.size()), &stmt, nullptr) != SQLITE_OK)
    return Status::Error(path_ + ": cannot prepare \"" + std::string(sql) + "\": " + Error());
  return Statement(stmt, db_);
}

Status Database::Migrate(const std::vector<Migration>& migrations) {
  SONOMAP_RETURN_IF_ERROR(Exec(
      "CREATE TABLE IF NOT EXISTS schema_migrations (version INTEGER PRIMARY KEY, name TEXT NOT NULL, "
      "applied_at_ns INTEGER NOT NULL)"));
  {
    // Finalised before the migrations run: an open statement would lock the
    // tables a migration drops.
    auto current = Prepare("SELECT COALESCE(MAX(version), 0) FROM schema_migrations");
    if (!current.ok()) return current.status();
    auto row = current->Step();
    if (!row.ok()) return row.status();
    schema_version_ = static_cast<int>(current->Int(0));
  }
  const int known = migrations.empty() ? 0 : migrations.back().version;
  if (schema_version_ > known)
    return Status::Error(path_ + ": the database has schema version " + std::to_string(schema_version_) +
                         ", newer than this server's " + std::to_string(known) + "; use a newer sonomap-server");
  for (const Migration& m : migrations) {
    if (m.version <= schema_version_) continue;
    SONOMAP_RETURN_IF_ERROR(Exec("BEGIN IMMEDIATE"));
    Status s = Exec(m.sql);
    if (s.ok()) {
      auto record = Prepare("INSERT INTO schema_migrations (version, name, applied_at_ns) VALUES (?, ?, ?)");
      if (!record.ok()) {
        s = record.status();
      } else {
        record->Bind(1, int64_t{m.version}).Bind(2, m.name).Bind(3, ToUnixNanos(UnixClock::now()));
        auto done = record->Step();
        if (!done.ok()) s = done.status();
      }
    }
    if (!s.ok()) {
      (void)Exec("ROLLBACK");
      return Status::Error("migration " + m.name + " failed: " + s.message());
    }
    SONOMAP_RETURN_IF_ERROR(Exec("COMMIT"));
    schema_version_ = m.version;
  }
  return OkStatus();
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

}  // namespace sonomap::storage
