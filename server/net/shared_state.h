#pragma once
// What every connection of the server reads, and the registry of the live
// sessions (the broadcast hub the viewer's channel joins). Owned by the
// Server; outlives every session.

#include <string>

#include "server/api/metrics.h"
#include "server/api/rest.h"
#include "server/ingest/ingest_service.h"
#include "server/net/auth.h"
#include "server/net/session_registry.h"

namespace sonomap::net {

struct ServerOptions {
  std::string host = "127.0.0.1";
  uint16_t port = 8080;  // 0: any free port
  int threads = 2;
  size_t body_limit = 64 * 1024;  // HTTP request bodies, bytes
  int timeout_s = 30;             // idle HTTP connection
  size_t message_limit = 64 * 1024 * 1024;  // one WebSocket message (a Hello carries the map)
  size_t write_queue_limit = 4096;           // messages queued to a slow agent before it is dropped
  uint32_t max_frames_in_flight = 256;       // the window each agent is given in its Welcome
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
};

}  // namespace sonomap::net
