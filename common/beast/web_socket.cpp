// The one instantiation of Beast's WebSocket protocol (see web_socket.h).
#include "common/beast/web_socket.h"

#include <boost/asio/bind_executor.hpp>
#include <boost/beast/websocket/stream.hpp>
#include <utility>

namespace sonomap::net {

namespace websocket = boost::beast::websocket;

struct WebSocket::Impl {
  explicit Impl(MaybeTlsStream stream) : ws(std::move(stream)) {}
  websocket::stream<MaybeTlsStream> ws;

  // Boost 1.81's any_completion_handler reports an any_completion_executor,
  // which Beast's internal posts cannot require blocking.never of; bound to
  // the stream's executor they compile, and every handler of Sonomap's runs
  // there anyway (see the header).
  template <class Handler>
  auto OnStream(Handler handler) {
    return boost::asio::bind_executor(ws.get_executor(), std::move(handler));
  }
};

WebSocket::WebSocket(MaybeTlsStream stream) : impl_(std::make_unique<Impl>(std::move(stream))) {}
WebSocket::~WebSocket() = default;
WebSocket::WebSocket(WebSocket&&) noexcept = default;
WebSocket& WebSocket::operator=(WebSocket&&) noexcept = default;

WebSocket::executor_type WebSocket::get_executor() noexcept { return impl_->ws.get_executor(); }
MaybeTlsStream& WebSocket::next_layer() noexcept { return impl_->ws.next_layer(); }
const MaybeTlsStream& WebSocket::next_layer() const noexcept { return impl_->ws.next_layer(); }

void WebSocket::set_option(const websocket::stream_base::timeout& timeouts) { impl_->ws.set_option(timeouts); }
void WebSocket::set_option(websocket::stream_base::decorator decorator) { impl_->ws.set_option(std::move(decorator)); }
void WebSocket::set_option(const websocket::permessage_deflate& deflate) { impl_->ws.set_option(deflate); }

websocket::permessage_deflate AgentLinkCompression() {
  websocket::permessage_deflate deflate;
  deflate.client_enable = true;
  deflate.server_enable = true;
  deflate.msg_size_threshold = 512;
  // Level 3, the last of zlib's fast strategy: frames are mostly noise-like
  // bytes, where a longer search finds little (tests/bench/wire_bytes.sh:
  // room-1src 2.82 KB a frame at 3, 2.79 KB at Beast's default of 8, 2.88 KB
  // at 1) and costs a robot several times the CPU (the ingest bench's 200
  // robots, on one machine with the server, sent half their frames at 8).
  deflate.compLevel = 3;
  return deflate;
}
void WebSocket::read_message_max(std::size_t bytes) { impl_->ws.read_message_max(bytes); }
void WebSocket::binary(bool binary) { impl_->ws.binary(binary); }
bool WebSocket::got_binary() const { return impl_->ws.got_binary(); }
bool WebSocket::is_message_done() const { return impl_->ws.is_message_done(); }

void WebSocket::async_accept(const boost::beast::http::request<boost::beast::http::string_body>& request,
                             Done handler) {
  impl_->ws.async_accept(request, impl_->OnStream(std::move(handler)));
}
void WebSocket::async_handshake(websocket::response_type& response, std::string_view host, std::string_view target,
                                Done handler) {
  impl_->ws.async_handshake(response, host, target, impl_->OnStream(std::move(handler)));
}
void WebSocket::async_read(boost::beast::flat_buffer& buffer, DoneWithBytes handler) {
  impl_->ws.async_read(buffer, impl_->OnStream(std::move(handler)));
}
void WebSocket::async_read_some(boost::asio::mutable_buffer buffer, DoneWithBytes handler) {
  impl_->ws.async_read_some(buffer, impl_->OnStream(std::move(handler)));
}
void WebSocket::async_write(boost::asio::const_buffer buffer, DoneWithBytes handler) {
  impl_->ws.async_write(buffer, impl_->OnStream(std::move(handler)));
}
void WebSocket::async_close(const websocket::close_reason& reason, Done handler) {
  impl_->ws.async_close(reason, impl_->OnStream(std::move(handler)));
}

}  // namespace sonomap::net
