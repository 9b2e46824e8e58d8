#pragma once
// What REST knows of the other servers of a sharded deployment
// (deploy/shards/README.md), as the peer directory last saw them
// (server/net/peer_directory.h): GET /api/v1/sites gathers their sites,
// GET /api/v1/shards reports their health.

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace sonomap::api {

struct ShardState {
  std::string name, url;
  bool reachable = false;
  std::string error;             // why it is not, when it is not
  int64_t checked_unix_ms = 0;   // the last try (0: none yet)
  int64_t answered_unix_ms = 0;  // the last answer (0: none yet)
  std::string sites_json;        // its last answer to GET /api/v1/sites?scope=local, a JSON array ("" before one)
};

struct Shards {
  std::string self;                              // this server's shard name ("": not sharded)
  std::function<std::vector<ShardState>()> peers;  // the others, as last seen
};

}  // namespace sonomap::api
