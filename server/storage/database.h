#pragma once
// The server's SQLite database: a sqlite::Connection (common/sqlite, WAL,
// foreign keys, a busy timeout, NORMAL or FULL durability, prepared
// statements) migrated on open. A Database is used from one thread at a time
// (the writer thread owns its own; readers and the mapping feed open theirs).

#include <memory>
#include <string>
#include <vector>

#include "common/sqlite/sqlite.h"
#include "common/status.h"
#include "server/storage/migrations.h"

namespace sonomap::storage {

using DatabaseOptions = sqlite::Options;
using Statement = sqlite::Statement;

class Database : public sqlite::Connection {
 public:
  // Opens (creating if needed) and migrates `path`. A database from a newer
  // schema than `migrations` know is refused.
  static Result<std::unique_ptr<Database>> Open(const std::string& path, const DatabaseOptions& options = {},
                                                const std::vector<Migration>& migrations = EmbeddedMigrations());
  int schema_version() const { return schema_version_; }

 private:
  Database(sqlite3* db, std::string path) : sqlite::Connection(db, std::move(path)) {}
  Status Migrate(const std::vector<Migration>& migrations);
  // Refuses another program's database, or one of a newer schema than `migrations`.
  Status CheckOurs(const std::vector<Migration>& migrations);
  int schema_version_ = 0;
};

}  // namespace sonomap::storage
