#pragma once
// One agent on /ws/agent (proto/sonomap/v1/agent.proto): binary messages,
// one AgentMessage or ServerMessage each. Everything runs on the
// connection's strand; the writer's and the feed's callbacks are posted back
// to it. A protocol error sends an Error and closes the socket with a
// reason. Writes go through a bounded queue that starts writing when it goes
// from empty to one; an agent too slow to read is dropped.

#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http/message.hpp>
#include <boost/beast/http/string_body.hpp>
#include <atomic>
#include <boost/asio/steady_timer.hpp>
#include <chrono>
#include <deque>
#include <limits>
#include <memory>
#include <optional>
#include <string>

#include "common/beast/web_socket.h"
#include "common/beast/write_queue.h"
#include "server/net/shared_state.h"
#include "server/net/aliases.h"

namespace sonomap::net {

class AgentSession : public std::enable_shared_from_this<AgentSession> {
 public:
  // `upgrade_principal`: who the upgrade request's bearer token named, if it
  // had one (then the Hello's token may be empty).
  AgentSession(MaybeTlsStream stream, SharedState& shared, std::unique_ptr<ConnectionLimits::Slot> slot,
               std::optional<Principal> upgrade_principal);
  ~AgentSession();

  // Accepts the upgrade `request` and starts reading; joins the registry.
  void Run(beast::http::request<beast::http::string_body> request);
  // Queues a message from any thread (posted to the strand).
  void Send(std::shared_ptr<const std::string> message);
  // Closes this connection (from any thread) because another one resumed
  // its session: two live connections on one session would race.
  void Supersede(int64_t session_id);
  int64_t session_id() const { return session_id_.load(); }

 private:
  enum class State { kAwaitHello, kOpening, kOpen, kClosing, kClosed };

  void OnAccept(beast::error_code ec);
  void Read();
  // Closes the socket without a word (a deadline passed, or the peer cannot
  // keep up); the session stays open for a resume.
  void Cut();
  void OnReadSome(beast::error_code ec, size_t bytes);
  void OnRead(beast::error_code ec);
  void OnHello(const v1::Hello& hello);
  void OnOpened(const std::optional<ingest::OpenedSession>& opened, const std::optional<ingest::SessionError>& error);
  void OnFrame(v1::Frame frame);
  void OnCommitted(int64_t seq, std::chrono::steady_clock::time_point received, const Status& status,
                   ingest::FrameWriter::Outcome outcome);
  void OnEnd(const v1::EndSession& end);
  void OnClosed(const Status& status, int64_t frames);
  // Sends an Error, then closes with a policy-violation code and the message.
  void Fail(v1::Error::Code code, const std::string& message);
  // One Ack in the queue at a time, carrying the latest acked seq when written.
  void QueueAck();
  void SendMessage(const v1::ServerMessage& m);
  void Enqueue(std::shared_ptr<const std::string> message);
  void WriteFront();
  void OnWrite(beast::error_code ec, size_t bytes);
  void CloseIfDrained(beast::websocket::close_code code, const std::string& reason);

  WebSocket ws_;
  SharedState& shared_;
  std::unique_ptr<ConnectionLimits::Slot> slot_;
  std::optional<Principal> upgrade_principal_;
  std::string url_site_;  // the upgrade URL's ?site= ("" when absent): the Hello must name it
  asio::steady_timer hello_deadline_;
  // Armed at a message's first byte, cancelled when it is whole: a message
  // trickled in a byte at a time holds a slot and message memory, and
  // Beast's idle timeout restarts with every byte.
  asio::steady_timer message_deadline_;
  bool message_begun_ = false;
  std::atomic<int64_t> session_id_{0};  // once open; read by other sessions' Supersede
  beast::flat_buffer buffer_;
  size_t charged_ = 0;  // of shared_.message_memory, for the message being read
  WriteQueue<std::shared_ptr<const std::string>> queue_;  // null: the Ack, filled in when written
  State state_ = State::kAwaitHello;
  ingest::OpenedSession session_;
  int64_t highest_seq_ = 0, acked_ = 0;
  int64_t last_time_ = std::numeric_limits<int64_t>::min();
  bool ack_queued_ = false, close_after_writes_ = false, closing_ = false;
  beast::websocket::close_code close_code_ = beast::websocket::close_code::normal;
  std::string close_reason_;
};

}  // namespace sonomap::net
