#include "server/net/listener.h"

#include "common/log.h"

#include <boost/asio/post.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core/bind_handler.hpp>

#include <cerrno>
#include <cstdio>

#include "server/net/http_session.h"

namespace sonomap::net {

Listener::Listener(asio::io_context& io, SharedState& shared)
    : io_(io), pause_(io), shared_(shared), acceptor_(asio::make_strand(io)) {}

Result<uint16_t> Listener::Bind() {
  const ServerOptions& o = shared_.options;
  beast::error_code ec;
  const auto address = asio::ip::make_address(o.host == "localhost" ? "127.0.0.1" : o.host, ec);
  if (ec) return Status::Error("--listen: \"" + o.host + "\" is not an IP address");
  const tcp::endpoint endpoint(address, o.port);
  acceptor_.open(endpoint.protocol(), ec);
  if (!ec) acceptor_.set_option(asio::socket_base::reuse_address(true), ec);
  if (!ec) acceptor_.bind(endpoint, ec);
  if (!ec) acceptor_.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) return Status::Error("--listen " + o.host + ":" + std::to_string(o.port) + ": " + ec.message());
  return acceptor_.local_endpoint().port();
}

void Listener::Accept() {
  acceptor_.async_accept(asio::make_strand(io_), beast::bind_front_handler(&Listener::OnAccept, shared_from_this()));
}

void Listener::Close() {
  asio::post(acceptor_.get_executor(), [self = shared_from_this()] {
    beast::error_code ec;
    self->acceptor_.close(ec);
  });
}

void Listener::OnAccept(beast::error_code ec, tcp::socket socket) {
  if (ec == asio::error::operation_aborted || !acceptor_.is_open()) return;
  // By errno value: accept's errors are the system's, and comparing with
  // asio's enumerators goes through a category whose vptr UBSan rejects.
  const int error = ec.value();
  if (ec && (error == EMFILE || error == ENFILE || error == ENOBUFS || error == ENOMEM)) {
    // Retrying at once would spin a core on the same error: pause, so the
    // connections that do exist (health checks among them) get served.
    if (!out_of_descriptors_)
      LogWarn("accept_paused", "accept: " + ec.message() + "; pausing accepts (open connections: " +
                                   std::to_string(shared_.limits.total()) + ")");
    out_of_descriptors_ = true;
    ++shared_.metrics.accept_pauses;
    pause_.expires_after(std::chrono::milliseconds(100));
    pause_.async_wait([self = shared_from_this()](beast::error_code wait_ec) {
      if (!wait_ec) asio::post(self->acceptor_.get_executor(), [self] { self->Accept(); });
    });
    return;
  }
  if (!ec) {
    out_of_descriptors_ = false;
    beast::error_code peer_ec;
    const auto peer = socket.remote_endpoint(peer_ec);
    auto slot = shared_.limits.Admit(peer_ec ? std::string("?") : peer.address().to_string());
    if (!slot) {
      ++shared_.metrics.connections_refused;
      socket.close(peer_ec);  // over a cap: refuse at once, before reading anything
    } else {
      std::make_shared<HttpSession>(std::move(socket), shared_, std::move(slot))->Start();
    }
  }
  Accept();
}

}  // namespace sonomap::net
