#include "server/net/server.h"

#include <boost/asio/ip/address.hpp>
#include <boost/asio/signal_set.hpp>
#include <thread>
#include <vector>

#include "server/net/listener.h"

namespace sonomap::net {

namespace asio = boost::asio;

bool IsLoopback(const std::string& host) {
  if (host == "localhost") return true;
  boost::system::error_code ec;
  const auto a = asio::ip::make_address(host, ec);
  return !ec && a.is_loopback();
}

Server::Server(ServerOptions options, Auth auth, api::RestApi& rest, api::Metrics& metrics, ingest::IngestService& ingest)
    : options_(std::move(options)),
      auth_(std::move(auth)),
      shared_(std::make_unique<SharedState>(options_, auth_, rest, metrics, ingest)),
      io_(options_.threads) {}

Server::~Server() = default;

Result<uint16_t> Server::Bind() {
  listener_ = std::make_shared<Listener>(io_, *shared_);
  return listener_->Bind();
}

void Server::Run() {
  asio::signal_set signals(io_, SIGINT, SIGTERM);
  signals.async_wait([this](boost::system::error_code, int) { Stop(); });
  listener_->Accept();
  std::vector<std::thread> threads;
  for (int i = 1; i < options_.threads; ++i) threads.emplace_back([this] { io_.run(); });
  io_.run();
  for (auto& t : threads) t.join();
}

void Server::Stop() {
  if (listener_) listener_->Close();
  // Open keep-alive connections would keep run() going; stop the loop once
  // the listener is closed (requests in flight are abandoned).
  io_.stop();
}

}  // namespace sonomap::net
