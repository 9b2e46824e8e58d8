#include "server/storage/database.h"

#include "common/time.h"

#include <unistd.h>

#include <filesystem>

namespace sonomap::storage {

Result<std::unique_ptr<Database>> Database::Open(const std::string& path, const DatabaseOptions& options,
                                                 const std::vector<Migration>& migrations) {
  // An existing file is checked read-only first: another program's database,
  // or one of a newer schema, is refused unchanged (opening it for writing
  // switches it to WAL, which rewrites its header).
  // (A file this process may not write cannot be changed: it is refused as
  // read-only below.)
  std::error_code ec;
  if (std::filesystem::is_regular_file(path, ec) && std::filesystem::file_size(path, ec) > 0 && ::access(path.c_str(), W_OK) == 0) {
    sqlite3* raw = nullptr;
    const int rc = sqlite3_open_v2(path.c_str(), &raw, SQLITE_OPEN_READONLY | SQLITE_OPEN_NOMUTEX, nullptr);
    std::unique_ptr<Database> peek(new Database(raw, path));
    if (rc != SQLITE_OK)
      return Status::Error(path + ": cannot open the database: " + (raw ? sqlite3_errmsg(raw) : sqlite3_errstr(rc)));
    SONOMAP_RETURN_IF_ERROR(peek->CheckOurs(migrations));
  }
  Status status;
  sqlite3* raw = OpenRaw(path, status);
  std::unique_ptr<Database> db(new Database(raw, path));
  SONOMAP_RETURN_IF_ERROR(status);
  // SQLite opens a file it may not write read-only without a word; the
  // server would start and then fail every Hello.
  if (sqlite3_db_readonly(raw, "main") == 1)
    return Status::Error(path + ": the database is read-only (check the file's and its folder's permissions)");
  SONOMAP_RETURN_IF_ERROR(Configure(*db, options));
  SONOMAP_RETURN_IF_ERROR(db->Migrate(migrations));
  return db;
}

Status Database::CheckOurs(const std::vector<Migration>& migrations) {
  // Another application's database is not ours to add tables to.
  auto tables = Prepare("SELECT COUNT(*), COALESCE(SUM(name = 'schema_migrations'), 0) FROM sqlite_master WHERE type = 'table'");
  if (!tables.ok()) return Status::Error(path() + ": not a readable SQLite database: " + tables.message());
  auto row = tables->Step();
  if (!row.ok()) return Status::Error(path() + ": " + row.message());
  if (tables->Int(0) > 0 && tables->Int(1) == 0)
    return Status::Error(path() + ": not a Sonomap database (it has " + std::to_string(tables->Int(0)) +
                         " tables and no schema_migrations); refusing to change it");
  if (tables->Int(1) == 0) return OkStatus();
  auto current = Prepare("SELECT COALESCE(MAX(version), 0) FROM schema_migrations");
  if (!current.ok()) return current.status();
  auto version = current->Step();
  if (!version.ok()) return version.status();
  const int known = migrations.empty() ? 0 : migrations.back().version;
  if (current->Int(0) > known)
    return Status::Error(path() + ": the database has schema version " + std::to_string(current->Int(0)) +
                         ", newer than this server's " + std::to_string(known) + "; use a newer sonomap-server");
  return OkStatus();
}

Status Database::Migrate(const std::vector<Migration>& migrations) {
  SONOMAP_RETURN_IF_ERROR(CheckOurs(migrations));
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
  for (const Migration& m : migrations) {  // a newer schema was refused by CheckOurs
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

}  // namespace sonomap::storage
