#pragma once
// The other servers of a sharded deployment (deploy/shards/README.md: sites
// spread over several sonomap-server processes behind HAProxy), watched
// from this one: every `poll_s` each peer's own sites
// (GET /api/v1/sites?scope=local) and so whether it answers. REST gathers
// them into one site list (GET /api/v1/sites: every shard's sites, each
// with its shard) and reports each shard's health (GET /api/v1/shards), so
// a client behind the proxy sees the whole fleet from any server.
//
// A peer's sites are the last ones it answered, and stay listed (marked
// unreachable) while it is down: its sites still exist, they wait. The
// watch runs on its own thread with its own I/O; each request is bounded by
// `timeout_s`, so a hung peer costs that, never a REST request's time.
// Plain HTTP only: the shards talk on the deployment's private network, and
// TLS, where wanted, ends at the proxy (`--insecure` on the servers).

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "common/host_port.h"
#include "common/status.h"
#include "server/api/shards.h"

namespace sonomap::net {

struct PeerShard {
  std::string name;  // a site-like name: s1, eu-1
  std::string host;
  uint16_t port = 0;
  std::string url() const { return "http://" + HostPort{host, port}.text(); }
};

// "NAME=http://HOST:PORT,..." (the --shard-peers setting); an error names
// the part that is wrong.
Result<std::vector<PeerShard>> ParseShardPeers(const std::string& text);

class PeerDirectory {
 public:
  // `token`: a viewer (or admin) token every peer accepts, "" without --auth.
  PeerDirectory(std::vector<PeerShard> peers, std::string token, double poll_s = 2, double timeout_s = 2);
  ~PeerDirectory();  // stops the watch and joins its thread
  PeerDirectory(const PeerDirectory&) = delete;
  PeerDirectory& operator=(const PeerDirectory&) = delete;

  // Every peer's state as last seen, in the order given.
  std::vector<api::ShardState> Shards() const;

 private:
  struct Io;
  void Record(size_t peer, bool reachable, std::string error, std::string sites_json);

  mutable std::mutex mutex_;
  std::vector<api::ShardState> shards_;
  std::unique_ptr<Io> io_;
  std::thread thread_;
};

}  // namespace sonomap::net
