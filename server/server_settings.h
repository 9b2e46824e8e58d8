#pragma once
// sonomap-server's settings: the one table (common/settings.h) from which
// its flags, --config keys, SONOMAP_* variables, --help and server/README.md's
// table all come. Each default is the bound field's initial value below or
// in net::ServerOptions, written nowhere else.

#include <optional>
#include <string>
#include <vector>

#include "common/settings.h"
#include "server/ingest/ingest_service.h"
#include "server/net/shared_state.h"

namespace sonomap::server {

struct ServerSettings {
  std::string db = "./sonomap.db";
  std::string listen = "127.0.0.1:8080";  // HOST:PORT, checked by main
  std::optional<std::string> auth, tls_cert, tls_key, web;
  bool insecure = false;
  std::string synchronous = "normal";
  std::string log_format = "text";
  std::string log_level = "info";
  long long max_map_cells = static_cast<long long>(ingest::IngestService::kDefaultMaxMapCells);
  std::string frames_retention = "30d";  // ingest::FrameRetentionOptions::keep_s says why
  std::optional<std::string> frames_retention_sites, archive_dir;
  double retention_check_s = 600;
  std::optional<std::string> shard_name, shard_peers;
  net::ServerOptions options;  // the network's limits and timeouts, bound field by field
};

inline constexpr char kEnvPrefix[] = "SONOMAP";

// The table, bound to `settings` (which must outlive it).
std::vector<Setting> ServerSettingsTable(ServerSettings& settings);

}  // namespace sonomap::server
