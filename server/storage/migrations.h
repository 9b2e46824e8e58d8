#pragma once
// Schema migrations: numbered SQL scripts (migrations/NNNN_name.sql),
// embedded at build time.

#include <string>
#include <vector>

namespace sonomap::storage {

struct Migration {
  int version;
  std::string name;
  std::string sql;
};

// The migrations of this build, in version order.
const std::vector<Migration>& EmbeddedMigrations();

}  // namespace sonomap::storage
