#pragma once
// What every connection of the server reads, and the registry of the live
// sessions (the broadcast hub the viewer's channel joins). Owned by the
// Server; outlives every session.

#include <boost/asio/ssl/context.hpp>
#include <boost/asio/thread_pool.hpp>
#include <string>

#include "server/api/metrics.h"
#include "server/api/rest.h"
#include "server/ingest/ingest_service.h"
#include "server/net/auth.h"
#include "server/net/connection_limits.h"
#include "server/net/session_registry.h"
#include "server/net/aliases.h"

namespace sonomap::live {
class ViewerHub;
}  // namespace sonomap::live

namespace sonomap::net {

struct ServerOptions {
  std::string host = "127.0.0.1";
  uint16_t port = 8080;  // 0: any free port
  int threads = 2;
  size_t body_limit = 64 * 1024;    // HTTP request bodies, bytes (413 beyond)
  size_t header_limit = 16 * 1024;  // HTTP request headers, bytes (431 beyond)
  int timeout_s = 30;               // idle HTTP connection
  // The first message (the Hello) may carry the site's map: this much only
  // when the upgrade request carried an agent's or admin's bearer token (or
  // auth is off); otherwise unauthenticated_message_limit. After the Welcome
  // a message is limited to what a frame of the session's shape can need.
  size_t message_limit = 64 * 1024 * 1024;
  size_t unauthenticated_message_limit = 256 * 1024;
  // All agent messages being received at once, in bytes (ByteBudget); at
  // least message_limit, so that one map can always pass.
  size_t message_memory = 256 * 1024 * 1024;
  int hello_timeout_s = 10;  // from the upgrade to a Hello, whatever arrives meanwhile
  int message_timeout_s = 60;  // from an agent message's first byte to its last
  double session_idle_timeout_s = 86400;     // silent this long (no connection): abandoned; 0 = never
  size_t max_connections = 1024;             // open sockets in all
  size_t max_connections_per_address = 64;   // from one client address
  size_t write_queue_limit = 4096;           // messages queued to a slow agent before it is dropped
  uint32_t max_frames_in_flight = 256;       // the window each agent is given in its Welcome
  size_t viewer_queue_messages = 256;        // events waiting for a viewer before it is closed as too slow
  size_t viewer_queue_bytes = 16 << 20;      // bytes waiting for a viewer (deltas merged) before the same
  double viewer_slow_timeout_s = 20;         // one write to a viewer taking longer: too slow
  int login_ttl_s = 12 * 3600;               // a viewer sign-in cookie's lifetime
  std::string web_root;  // --web: static files served for paths outside /api, /metrics, /ws; empty = none
};

class AgentSession;

struct SharedState {
  const ServerOptions& options;
  const Auth& auth;
  api::RestApi& rest;
  api::Metrics& metrics;
  ingest::IngestService& ingest;
  SessionRegistry<AgentSession> agents;
  asio::ssl::context* tls = nullptr;  // every connection speaks TLS; null: plain TCP. Owned by the Server
  live::ViewerHub* viewer_hub = nullptr;  // /ws/viewer's publisher; null: no maps, the channel says so
  asio::thread_pool* rest_workers = nullptr;  // where REST requests run: the Server's, set as it is made
  LoginSessions logins{options.login_ttl_s};
  SignInThrottle sign_in_throttle;
  ConnectionLimits limits{options.max_connections, options.max_connections_per_address};
  ByteBudget message_memory{options.message_memory};
};

}  // namespace sonomap::net
