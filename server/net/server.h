#pragma once
// The HTTP/WebSocket server, structured after Boost.Beast's advanced server:
// a listener accepts connections, each an HttpSession on its own strand that
// reads requests with a body limit and a timeout and answers them in order;
// an upgrade to /ws/agent becomes an AgentSession (the protocol of
// proto/sonomap/v1/agent.proto) with a bounded write queue.
// I/O runs on `threads` threads. Stop() (also on SIGINT/SIGTERM, see Run)
// stops accepting, lets sessions finish, and returns from Run.

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "common/status.h"
#include "server/api/metrics.h"
#include "server/api/rest.h"
#include "server/ingest/ingest_service.h"
#include "server/net/auth.h"

namespace sonomap::net {

struct ServerOptions {
  std::string host = "127.0.0.1";
  uint16_t port = 8080;  // 0: any free port
  int threads = 2;
  size_t body_limit = 64 * 1024;  // HTTP request bodies, bytes
  int timeout_s = 30;             // idle HTTP connection
  size_t message_limit = 64 * 1024 * 1024;  // one WebSocket message (a Hello carries the map)
  size_t write_queue_limit = 4096;           // messages queued to a slow agent before it is dropped
  std::string web_root;  // --web: static files served for paths outside /api, /metrics, /ws; empty = none
};

struct Shared;

// Whether `host` is a loopback address (127.0.0.0/8, ::1, localhost).
bool IsLoopback(const std::string& host);

class Server {
 public:
  Server(ServerOptions options, Auth auth, api::RestApi& rest, api::Metrics& metrics, ingest::IngestService& ingest);
  ~Server();
  // Binds the listening socket; the port actually bound (for port 0).
  Result<uint16_t> Bind();
  // Serves until Stop() or SIGINT/SIGTERM.
  void Run();
  void Stop();

 private:
  class Listener;
  ServerOptions options_;
  Auth auth_;
  api::RestApi& rest_;
  api::Metrics& metrics_;
  ingest::IngestService& ingest_;
  boost::asio::io_context io_;
  std::unique_ptr<Shared> shared_;  // what every session reads
  std::shared_ptr<Listener> listener_;
};

}  // namespace sonomap::net
