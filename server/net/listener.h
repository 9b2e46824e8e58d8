#pragma once
// Accepts connections and gives each to an HttpSession on a strand of its
// own (Beast's advanced server).

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core/error.hpp>
#include <memory>

#include "common/status.h"
#include "server/net/shared_state.h"
#include "server/net/aliases.h"

namespace sonomap::net {

class Listener : public std::enable_shared_from_this<Listener> {
 public:
  Listener(asio::io_context& io, SharedState& shared);
  // Binds host:port of the options; the port bound (for port 0).
  Result<uint16_t> Bind();
  void Accept();
  // Stops accepting (posted to the acceptor's strand).
  void Close();

 private:
  void OnAccept(beast::error_code ec, asio::ip::tcp::socket socket);
  asio::io_context& io_;
  asio::steady_timer pause_;  // out of descriptors: wait before accepting again
  bool out_of_descriptors_ = false;   // said once per episode
  SharedState& shared_;
  asio::ip::tcp::acceptor acceptor_;
};

}  // namespace sonomap::net
