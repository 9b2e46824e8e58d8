#pragma once
// A WebSocket over a MaybeTlsStream whose asynchronous operations are
// compiled once, in web_socket.cpp. Beast's websocket::stream is a template
// whose operations are instantiated for each completion handler's type, in
// each file that starts one: the agent and viewer sessions and the uplink
// each compiled the whole protocol again, for TLS and for plain TCP, which
// was most of the project's build time. Here every handler is type-erased
// into an asio::any_completion_handler, so the protocol is instantiated once.
// Every handler runs on the stream's executor (the connection's strand), not
// on an executor of its own: a handler's associated executor is not kept.
//
// The members mirror websocket::stream's, for the ones Sonomap uses; their
// contracts are Beast's. Not thread-safe: use it on its connection's strand.
// beast::get_lowest_layer(ws) reaches the tcp_stream, for timeouts and the
// socket's options.

#include <boost/asio/any_completion_handler.hpp>
#include <boost/asio/buffer.hpp>
#include <boost/beast/core/error.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/http/message.hpp>
#include <boost/beast/http/string_body.hpp>
#include <boost/beast/websocket/error.hpp>
#include <boost/beast/websocket/option.hpp>
#include <boost/beast/websocket/rfc6455.hpp>
#include <boost/beast/websocket/stream_base.hpp>
#include <cstddef>
#include <memory>
#include <string_view>

#include "common/beast/maybe_tls_stream.h"

namespace sonomap::net {

// The agent link's compression: permessage-deflate (RFC 7692), offered by
// the agent and accepted by the server, so either end without it still
// talks plainly to the other. Frames are deflated with the context kept
// from one to the next (the same walls, the same scan shapes) and their
// noise digits already dropped (laser ranges to the sensor's resolution,
// sensor/laser.h): 3.7 KB to about 2.8 KB a frame. Messages under 512 bytes
// (acks, end of session) go as they are. The size limits hold after
// inflation (Beast checks read_message_max against the inflated bytes).
boost::beast::websocket::permessage_deflate AgentLinkCompression();

class WebSocket {
 public:
  using executor_type = MaybeTlsStream::executor_type;
  using Done = boost::asio::any_completion_handler<void(boost::beast::error_code)>;
  using DoneWithBytes = boost::asio::any_completion_handler<void(boost::beast::error_code, std::size_t)>;

  explicit WebSocket(MaybeTlsStream stream);
  ~WebSocket();
  WebSocket(WebSocket&&) noexcept;
  WebSocket& operator=(WebSocket&&) noexcept;

  executor_type get_executor() noexcept;
  MaybeTlsStream& next_layer() noexcept;
  const MaybeTlsStream& next_layer() const noexcept;

  void set_option(const boost::beast::websocket::stream_base::timeout& timeouts);
  void set_option(boost::beast::websocket::stream_base::decorator decorator);
  void set_option(const boost::beast::websocket::permessage_deflate& deflate);
  void read_message_max(std::size_t bytes);
  void binary(bool binary);
  bool got_binary() const;
  bool is_message_done() const;

  // Server side: answers the upgrade `request`, already read.
  void async_accept(const boost::beast::http::request<boost::beast::http::string_body>& request, Done handler);
  // Client side: `response` receives the server's answer (also when it declines).
  void async_handshake(boost::beast::websocket::response_type& response, std::string_view host,
                       std::string_view target, Done handler);
  void async_read(boost::beast::flat_buffer& buffer, DoneWithBytes handler);
  void async_read_some(boost::asio::mutable_buffer buffer, DoneWithBytes handler);
  // One whole message of `buffer`, which must stay valid until the handler.
  void async_write(boost::asio::const_buffer buffer, DoneWithBytes handler);
  void async_close(const boost::beast::websocket::close_reason& reason, Done handler);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sonomap::net
