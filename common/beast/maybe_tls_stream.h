#pragma once
// A TCP stream that is TLS or plain, chosen when it is made: the server with
// --tls-cert speaks only TLS, the agent TLS for wss:// URLs. One type, so the
// HTTP, agent and viewer sessions and the uplink are written once (Beast's
// "flex" examples template every session on the stream instead, which
// compiles each of them twice). It models Beast's AsyncStream, it is movable
// (an HTTP session hands it to the WebSocket session it upgrades to), and
// beast::get_lowest_layer() reaches the tcp_stream under either, for
// timeouts and the socket's options.

#include <array>
#include <boost/asio/any_completion_handler.hpp>
#include <boost/asio/buffer.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/beast/core/tcp_stream.hpp>
#include <boost/beast/ssl/ssl_stream.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <boost/beast/websocket/teardown.hpp>
#include <memory>
#include <optional>
#include <utility>

namespace sonomap::net {

class MaybeTlsStream {
 public:
  using executor_type = boost::beast::tcp_stream::executor_type;
  using TlsStream = boost::beast::ssl_stream<boost::beast::tcp_stream>;

  // `tls` null: plain TCP. Otherwise TLS with that context, which must
  // outlive the stream (the server's or the uplink's own).
  MaybeTlsStream(boost::asio::ip::tcp::socket socket, boost::asio::ssl::context* tls) {
    if (tls)
      tls_ = std::make_unique<TlsStream>(boost::beast::tcp_stream(std::move(socket)), *tls);
    else
      plain_.emplace(std::move(socket));
  }
  MaybeTlsStream(const executor_type& executor, boost::asio::ssl::context* tls) {
    if (tls)
      tls_ = std::make_unique<TlsStream>(boost::beast::tcp_stream(executor), *tls);
    else
      plain_.emplace(executor);
  }
  MaybeTlsStream(MaybeTlsStream&&) = default;
  MaybeTlsStream& operator=(MaybeTlsStream&&) = default;

  bool is_tls() const { return tls_ != nullptr; }
  // Only when is_tls(): the handshake, SNI and verification.
  TlsStream& tls() { return *tls_; }

  executor_type get_executor() noexcept { return next_layer().get_executor(); }
  boost::beast::tcp_stream& next_layer() noexcept { return tls_ ? tls_->next_layer() : *plain_; }
  const boost::beast::tcp_stream& next_layer() const noexcept { return tls_ ? tls_->next_layer() : *plain_; }

  // Any buffer sequence and handler: both are erased here, and the reads and
  // writes of TLS and of plain TCP are compiled once, in maybe_tls_stream.cpp,
  // rather than for every operation of every protocol above (the WebSocket
  // and HTTP operations each start their own). A read fills the sequence's
  // first non-empty buffer; a write sends at most its first kMaxWriteBuffers
  // buffers. Both are allowed of read_some and write_some, and the composed
  // operations above loop until they have what they need. Handlers run on
  // this stream's executor.
  template <class MutableBufferSequence, class ReadHandler>
  void async_read_some(const MutableBufferSequence& buffers, ReadHandler&& handler) {
    boost::asio::mutable_buffer first;
    for (auto it = boost::asio::buffer_sequence_begin(buffers); it != boost::asio::buffer_sequence_end(buffers); ++it) {
      first = *it;
      if (first.size() > 0) break;
    }
    ReadSome(first, Handler(std::forward<ReadHandler>(handler)));
  }
  template <class ConstBufferSequence, class WriteHandler>
  void async_write_some(const ConstBufferSequence& buffers, WriteHandler&& handler) {
    ConstBuffers some;
    for (auto it = boost::asio::buffer_sequence_begin(buffers);
         it != boost::asio::buffer_sequence_end(buffers) && some.count < some.buffers.size(); ++it)
      some.buffers[some.count++] = *it;
    WriteSome(some, Handler(std::forward<WriteHandler>(handler)));
  }

  // The WebSocket close's last step (Beast finds these by ADL): TLS sends its
  // close_notify, plain TCP shuts the socket down.
  friend void teardown(boost::beast::role_type role, MaybeTlsStream& stream, boost::beast::error_code& ec) {
    using boost::beast::websocket::teardown;
    if (stream.tls_)
      teardown(role, *stream.tls_, ec);
    else
      teardown(role, *stream.plain_, ec);
  }
  template <class TeardownHandler>
  friend void async_teardown(boost::beast::role_type role, MaybeTlsStream& stream, TeardownHandler&& handler) {
    using boost::beast::websocket::async_teardown;
    if (stream.tls_)
      async_teardown(role, *stream.tls_, std::forward<TeardownHandler>(handler));
    else
      async_teardown(role, *stream.plain_, std::forward<TeardownHandler>(handler));
  }

 private:
  using Handler = boost::asio::any_completion_handler<void(boost::beast::error_code, std::size_t)>;
  static constexpr std::size_t kMaxWriteBuffers = 16;
  struct ConstBuffers {
    std::array<boost::asio::const_buffer, kMaxWriteBuffers> buffers;
    std::size_t count = 0;
    const boost::asio::const_buffer* begin() const { return buffers.data(); }
    const boost::asio::const_buffer* end() const { return buffers.data() + count; }
  };
  void ReadSome(boost::asio::mutable_buffer buffer, Handler handler);
  void WriteSome(const ConstBuffers& buffers, Handler handler);

  std::unique_ptr<TlsStream> tls_;
  std::optional<boost::beast::tcp_stream> plain_;
};

}  // namespace sonomap::net
