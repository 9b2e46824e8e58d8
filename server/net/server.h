#pragma once
// The HTTP/WebSocket server, structured after Boost.Beast's advanced server
// and chat-multi: a Listener (listener.h) accepts connections, each an
// HttpSession (http_session.h) on its own strand; an upgrade to /ws/agent
// becomes an AgentSession (agent_session.h). What they share, with the
// registry of live sessions, is the SharedState (shared_state.h).
// I/O runs on `threads` threads, REST requests on as many workers of their
// own, two at least (a long one, a session's frames, stalls neither the
// sockets nor the other requests). Stop() (also on SIGINT/SIGTERM, see Run)
// stops accepting and stops the I/O threads: requests in flight are
// abandoned, while every frame already handed to the writer is committed
// when the writer stops (server/main.cpp).

#include <boost/asio/io_context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/thread_pool.hpp>
#include <memory>
#include <string>

#include "common/status.h"
#include "server/net/shared_state.h"
#include "server/net/aliases.h"

namespace sonomap::net {

class Listener;

// Whether `host` is a loopback address (127.0.0.0/8, ::1, localhost).
bool IsLoopback(const std::string& host);

class Server {
 public:
  // `tls` (net/tls_context.h): every connection speaks TLS; null: plain TCP.
  Server(ServerOptions options, Auth auth, api::RestApi& rest, api::Metrics& metrics, ingest::IngestService& ingest,
         std::unique_ptr<asio::ssl::context> tls = nullptr);
  ~Server();
  // Binds the listening socket; the port actually bound (for port 0).
  Result<uint16_t> Bind();
  // Serves until Stop() or SIGINT/SIGTERM.
  void Run();
  void Stop();
  SharedState& shared() { return *shared_; }

 private:
  ServerOptions options_;
  Auth auth_;
  // Declared before io_, so destroyed after it: handlers still pending when
  // the loop stops are destroyed with io_, and the sessions they hold read
  // the shared state in their destructors.
  std::unique_ptr<asio::ssl::context> tls_;
  std::unique_ptr<SharedState> shared_;
  asio::io_context io_;
  std::shared_ptr<Listener> listener_;
  asio::steady_timer sweeper_;  // closes idle sessions (options.session_idle_timeout_s)
  // REST requests run here, off the I/O threads (http_session.h). Declared
  // last, so destroyed first: its destructor waits for the request being
  // answered, whose reply is posted to io_, still alive then.
  asio::thread_pool rest_workers_;
  void ScheduleSweep();
};

}  // namespace sonomap::net
