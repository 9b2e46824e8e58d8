#include "server/net/server.h"

#include <boost/asio/ip/address.hpp>
#include <boost/asio/signal_set.hpp>
#include <thread>
#include <vector>

#include <algorithm>
#include <boost/asio/post.hpp>

#include "server/net/agent_session.h"
#include "server/net/listener.h"

namespace sonomap::net {

bool IsLoopback(const std::string& host) {
  if (host == "localhost") return true;
  boost::system::error_code ec;
  const auto a = asio::ip::make_address(host, ec);
  return !ec && a.is_loopback();
}

Server::Server(ServerOptions options, Auth auth, api::RestApi& rest, api::Metrics& metrics, ingest::IngestService& ingest,
               std::unique_ptr<asio::ssl::context> tls)
    : options_(std::move(options)),
      auth_(std::move(auth)),
      tls_(std::move(tls)),
      shared_(std::make_unique<SharedState>(options_, auth_, rest, metrics, ingest)),
      io_(options_.threads),
      sweeper_(io_),
      rest_workers_(static_cast<size_t>(std::max(2, options_.threads))) {
  shared_->tls = tls_.get();
  shared_->rest_workers = &rest_workers_;
}

Server::~Server() = default;

Result<uint16_t> Server::Bind() {
  listener_ = std::make_shared<Listener>(io_, *shared_);
  return listener_->Bind();
}

void Server::Run() {
  asio::signal_set signals(io_, SIGINT, SIGTERM);
  signals.async_wait([this](boost::system::error_code, int) { Stop(); });
  listener_->Accept();
  ScheduleSweep();
  std::vector<std::thread> threads;
  for (int i = 1; i < options_.threads; ++i) threads.emplace_back([this] { io_.run(); });
  io_.run();
  for (auto& t : threads) t.join();
}

void Server::ScheduleSweep() {
  const double idle_s = options_.session_idle_timeout_s;
  if (!(idle_s > 0)) return;
  // A quarter of the timeout, between 1 s and a minute: a session is
  // abandoned at most 25 % (or a minute) after its time.
  const double period_s = std::clamp(idle_s / 4, 1.0, 60.0);
  sweeper_.expires_after(std::chrono::milliseconds(static_cast<int64_t>(period_s * 1000)));
  sweeper_.async_wait([this, idle_s](boost::system::error_code ec) {
    if (ec) return;
    std::vector<int64_t> live;
    for (const auto& agent : shared_->agents.Live())
      if (agent->session_id() != 0) live.push_back(agent->session_id());
    shared_->ingest.AbandonIdle(idle_s, std::move(live), [this](size_t n) { shared_->metrics.sessions_abandoned += n; });
    ScheduleSweep();
  });
}

void Server::Stop() {
  if (listener_) listener_->Close();
  boost::asio::post(io_, [this] { sweeper_.cancel(); });
  // Open keep-alive connections would keep run() going; stop the loop once
  // the listener is closed (requests in flight are abandoned).
  io_.stop();
}

}  // namespace sonomap::net
