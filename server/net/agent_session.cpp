#include "server/net/agent_session.h"

#include "common/log.h"

#include <algorithm>
#include <boost/asio/post.hpp>

#include <cstdio>

#include "common/time.h"
#include "server/net/request_checks.h"

namespace sonomap::net {

namespace {

// The most a Frame of this shape can take on the wire: every laser's ranges
// and every scan's powers as floats (5 bytes each, unpacked at worst), the
// peaks, plus room for the pose and the envelope. Larger is padding.
size_t FrameLimit(const sensor::SessionShape& shape) {
  size_t bytes = 64 * 1024;
  for (uint32_t rays : shape.laser_rays) bytes += 5 * size_t{rays} + 256;
  bytes += shape.processing.methods.size() * (5 * size_t{shape.azimuths} + 64 * 32 + 64);
  return bytes;
}

}  // namespace

AgentSession::AgentSession(MaybeTlsStream stream, SharedState& shared, std::unique_ptr<ConnectionLimits::Slot> slot,
                           std::optional<Principal> upgrade_principal)
    : ws_(std::move(stream)), shared_(shared), slot_(std::move(slot)), upgrade_principal_(std::move(upgrade_principal)),
      hello_deadline_(ws_.get_executor()),
      message_deadline_(ws_.get_executor()) {
  ++shared_.metrics.connections;
}

AgentSession::~AgentSession() {
  shared_.message_memory.Give(charged_);
  shared_.agents.Leave(this);
  if (const int64_t id = session_id_.load(); id != 0 && state_ != State::kClosing) shared_.ingest.Touch(id);
  --shared_.metrics.connections;
}

void AgentSession::Run(http::request<http::string_body> request) {
  shared_.agents.Join(shared_from_this());
  url_site_ = QuerySite(request.target());
  // Small messages (acks) must not wait for Nagle's algorithm (+40 ms with delayed ACKs).
  beast::error_code ec;
  beast::get_lowest_layer(ws_).socket().set_option(tcp::no_delay(true), ec);
  ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
  ws_.set_option(AgentLinkCompression());
  // Until a Hello is accepted, only a client that proved itself on the
  // upgrade (or any, with auth off) may send a message as large as a map.
  const bool trusted = upgrade_principal_.has_value() || !shared_.auth.enabled();
  ws_.read_message_max(trusted ? shared_.options.message_limit : shared_.options.unauthenticated_message_limit);
  ws_.binary(true);
  // A deadline, not an idle timeout: a trickled byte or a ping does not
  // extend it.
  hello_deadline_.expires_after(std::chrono::seconds(shared_.options.hello_timeout_s));
  hello_deadline_.async_wait([weak = weak_from_this()](beast::error_code ec) {
    auto self = weak.lock();
    if (ec || !self || self->state_ != State::kAwaitHello) return;
    ++self->shared_.metrics.hello_timeouts;
    self->Cut();
  });
  ws_.async_accept(request, beast::bind_front_handler(&AgentSession::OnAccept, shared_from_this()));
}

void AgentSession::Supersede(int64_t session_id) {
  asio::post(ws_.get_executor(), [self = shared_from_this(), session_id] {
    if (self->session_id_.load() != session_id || self->state_ == State::kClosed) return;
    self->Fail(v1::Error::CODE_SUPERSEDED,
               "session " + std::to_string(session_id) + " was resumed by another connection; this one is closed");
  });
}

void AgentSession::Send(std::shared_ptr<const std::string> message) {
  asio::post(ws_.get_executor(), [self = shared_from_this(), message = std::move(message)]() mutable {
    if (self->state_ != State::kClosed) self->Enqueue(std::move(message));
  });
}

void AgentSession::OnAccept(beast::error_code ec) {
  if (!ec) Read();
}

// A message is read a chunk at a time, each charged to the server's message
// memory first (ByteBudget); the whole message is handled once it is done.
void AgentSession::Read() {
  constexpr size_t kChunk = 64 * 1024;
  const size_t need = buffer_.size() + kChunk;  // what the message holds so far, and the next chunk
  if (need > charged_ && !shared_.message_memory.Take(need - charged_)) {
    ++shared_.metrics.message_memory_refusals;
    return Fail(v1::Error::CODE_OVERLOADED, "the server is receiving too much at once; retry later");
  }
  charged_ = std::max(charged_, need);
  ws_.async_read_some(buffer_.prepare(kChunk), beast::bind_front_handler(&AgentSession::OnReadSome, shared_from_this()));
}

void AgentSession::OnReadSome(beast::error_code ec, size_t bytes) {
  buffer_.commit(bytes);
  if (!ec && bytes > 0 && !message_begun_ && !ws_.is_message_done()) {
    message_begun_ = true;
    message_deadline_.expires_after(std::chrono::seconds(shared_.options.message_timeout_s));
    message_deadline_.async_wait([weak = weak_from_this()](beast::error_code ec) {
      auto self = weak.lock();
      if (ec || !self || !self->message_begun_ || self->state_ == State::kClosed) return;
      ++self->shared_.metrics.message_timeouts;
      self->Cut();  // the session itself stays open for a resume
    });
  }
  if (!ec && !ws_.is_message_done()) return Read();
  message_begun_ = false;
  message_deadline_.cancel();
  // What is charged becomes what the message holds, given back once it is handled.
  shared_.message_memory.Give(charged_);
  charged_ = 0;
  OnRead(ec);
}

void AgentSession::OnRead(beast::error_code ec) {
  if (ec == websocket::error::message_too_big) {
    // Beast has already failed the connection with close code 1009 (too big).
    ++shared_.metrics.bad_messages;
    state_ = State::kClosed;
    return;
  }
  if (ec) {  // closed, reset or timed out: the session stays open for a resume
    buffer_.consume(buffer_.size());
    return;
  }
  v1::AgentMessage message;
  const bool parsed = ws_.got_binary() && message.ParseFromArray(buffer_.data().data(), static_cast<int>(buffer_.size()));
  buffer_.consume(buffer_.size());
  // A map-sized Hello must not keep its buffer for the session's life (and
  // only here, before the next read points into it).
  if (buffer_.capacity() > 1024 * 1024) buffer_.shrink_to_fit();
  if (!parsed) {
    ++shared_.metrics.bad_messages;
    return Fail(v1::Error::CODE_BAD_MESSAGE, "expected a binary sonomap.v1.AgentMessage");
  }
  switch (message.body_case()) {
    case v1::AgentMessage::kHello: OnHello(message.hello()); break;
    case v1::AgentMessage::kFrame: OnFrame(std::move(*message.mutable_frame())); break;
    case v1::AgentMessage::kEndSession: OnEnd(message.end_session()); break;
    default:
      ++shared_.metrics.bad_messages;
      return Fail(v1::Error::CODE_BAD_MESSAGE, "an empty or unknown message type");
  }
  if (state_ != State::kClosed && state_ != State::kClosing) Read();
}

void AgentSession::OnHello(const v1::Hello& hello) {
  if (state_ != State::kAwaitHello) {
    ++shared_.metrics.bad_messages;
    return Fail(v1::Error::CODE_BAD_MESSAGE, "a second Hello in one connection");
  }
  // The Hello's token, else the upgrade's.
  const auto who = !hello.token().empty() || !upgrade_principal_ ? shared_.auth.Check(hello.token()) : upgrade_principal_;
  if (!who || who->role == Role::kViewer || (who->role == Role::kAgent && who->robot_id != hello.robot_id())) {
    ++shared_.metrics.auth_failures;
    return Fail(v1::Error::CODE_UNAUTHENTICATED, who ? "this token may not speak for robot \"" + hello.robot_id() + "\""
                                                     : "token refused");
  }
  // Behind a proxy that routed this connection by its URL's site, a Hello
  // for another site would put that site's frames on the wrong server.
  if (!url_site_.empty() && url_site_ != hello.site()) {
    ++shared_.metrics.bad_messages;
    return Fail(v1::Error::CODE_BAD_MESSAGE, "the Hello's site \"" + hello.site() + "\" is not the URL's site=\"" +
                                                 url_site_ + "\" (a proxy routes by the URL)");
  }
  if (who->role == Role::kAgent && !who->MayWriteSite(hello.site())) {
    ++shared_.metrics.auth_failures;
    return Fail(v1::Error::CODE_UNAUTHENTICATED, "this token may not write site \"" + hello.site() + "\"");
  }
  state_ = State::kOpening;
  hello_deadline_.cancel();
  auto self = shared_from_this();
  shared_.ingest.Open(hello, [self](const ingest::OpenedSession* opened, const ingest::SessionError* error) {
    std::optional<ingest::OpenedSession> copy;
    if (opened) copy = *opened;
    std::optional<ingest::SessionError> err;
    if (error) err = *error;
    asio::post(self->ws_.get_executor(), [self, copy = std::move(copy), err = std::move(err)] { self->OnOpened(copy, err); });
  });
}

void AgentSession::OnOpened(const std::optional<ingest::OpenedSession>& opened, const std::optional<ingest::SessionError>& error) {
  if (state_ != State::kOpening) return;
  if (!opened) {
    const auto code = static_cast<size_t>(error->code);
    if (code < shared_.metrics.sessions_refused.size()) ++shared_.metrics.sessions_refused[code];
    return Fail(error->code, error->message);
  }
  session_ = *opened;
  if (session_.already_closed) {
    // The agent missed our SessionClosed (its connection dropped): say it again.
    state_ = State::kClosing;
    return OnClosed(OkStatus(), session_.frame_count);
  }
  state_ = State::kOpen;
  session_id_ = session_.session_id;
  for (const auto& other : shared_.agents.Live())
    if (other.get() != this && other->session_id() == session_.session_id) other->Supersede(session_.session_id);
  ws_.read_message_max(FrameLimit(session_.shape));
  highest_seq_ = acked_ = session_.last_durable_seq;
  last_time_ = session_.last_time_unix_ns;
  ++shared_.metrics.sessions_opened;
  v1::ServerMessage m;
  auto& w = *m.mutable_welcome();
  w.set_session_id(static_cast<uint64_t>(session_.session_id));
  w.set_last_durable_seq(static_cast<uint64_t>(session_.last_durable_seq));
  w.set_max_frames_in_flight(shared_.options.max_frames_in_flight);
  SendMessage(m);
}

void AgentSession::OnFrame(v1::Frame frame) {
  ++shared_.metrics.frames_received;
  if (state_ != State::kOpen) {
    ++shared_.metrics.bad_messages;
    return Fail(v1::Error::CODE_BAD_MESSAGE, state_ == State::kOpening ? "a Frame before the Welcome" : "a Frame before Hello");
  }
  if (frame.seq() > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
    ++shared_.metrics.frames_rejected;
    return Fail(v1::Error::CODE_INVALID_FRAME, "frame.seq: expected at most 2^63-1, got " + std::to_string(frame.seq()));
  }
  const int64_t seq = static_cast<int64_t>(frame.seq());
  if (seq > 0 && seq <= highest_seq_) {
    // Seen already: durable or on its way. Resent frames go to the writer
    // again, which acks them only if they are the same as the stored ones.
    if (seq > acked_) {
      ++shared_.metrics.frames_duplicated;
      return;
    }
  } else if (seq != highest_seq_ + 1) {
    ++shared_.metrics.frames_rejected;
    return Fail(v1::Error::CODE_INVALID_FRAME, "frame " + std::to_string(seq) + ": expected seq " + std::to_string(highest_seq_ + 1));
  }
  // A resend is compared with the stored frame by the writer; its time is
  // not checked against the newest one.
  const bool resent = seq <= highest_seq_;
  const int64_t previous_time = resent ? std::numeric_limits<int64_t>::min() : last_time_;
  if (const Status s = sensor::ValidateFrame(frame, session_.shape, previous_time); !s.ok()) {
    ++shared_.metrics.frames_rejected;
    return Fail(v1::Error::CODE_INVALID_FRAME, s.message());
  }
  highest_seq_ = std::max(highest_seq_, seq);
  if (!resent) last_time_ = frame.time_unix_ns();
  const auto received = std::chrono::steady_clock::now();
  auto self = shared_from_this();
  const bool queued = shared_.ingest.writer().Submit(
      {session_.session_id, seq, frame.time_unix_ns(), ToUnixNanos(UnixClock::now()), frame.SerializeAsString()},
      [self, seq, received](const Status& status, ingest::FrameWriter::Outcome outcome) {
        asio::post(self->ws_.get_executor(),
                   [self, seq, received, status, outcome] { self->OnCommitted(seq, received, status, outcome); });
      });
  if (!queued) Fail(v1::Error::CODE_OVERLOADED, "the server cannot keep up; retry later");
}

void AgentSession::OnCommitted(int64_t seq, std::chrono::steady_clock::time_point received, const Status& status,
                               ingest::FrameWriter::Outcome outcome) {
  // The writer logs the details once; the agent retries after its backoff.
  if (!status.ok()) return Fail(v1::Error::CODE_INTERNAL, "storing frame " + std::to_string(seq) + " failed; retry later");
  if (outcome == ingest::FrameWriter::Outcome::kConflict) {
    ++shared_.metrics.frames_rejected;
    return Fail(v1::Error::CODE_INVALID_FRAME,
                "frame " + std::to_string(seq) + ": differs from the frame " + std::to_string(seq) + " already stored for this session");
  }
  (outcome == ingest::FrameWriter::Outcome::kStored ? shared_.metrics.frames_stored : shared_.metrics.frames_duplicated)++;
  shared_.metrics.ObserveIngestLatency(std::chrono::duration<double>(std::chrono::steady_clock::now() - received).count());
  acked_ = std::max(acked_, seq);
  QueueAck();
}

void AgentSession::OnEnd(const v1::EndSession& end) {
  if (state_ != State::kOpen) {
    ++shared_.metrics.bad_messages;
    return Fail(v1::Error::CODE_BAD_MESSAGE, "EndSession before Hello");
  }
  // The agent's count of its frames must be the server's: a session whose
  // last frames were never received is not closed as complete.
  if (end.last_seq() != static_cast<uint64_t>(highest_seq_)) {
    ++shared_.metrics.bad_messages;
    return Fail(v1::Error::CODE_BAD_MESSAGE, "end_session.last_seq: expected " + std::to_string(highest_seq_) +
                                                 " (the session's last frame received), got " + std::to_string(end.last_seq()));
  }
  state_ = State::kClosing;
  auto self = shared_from_this();
  // Posted behind every frame submitted so far: they are all durable, and
  // applied by the mapping engines, when it answers.
  shared_.ingest.Close(session_.session_id, ToUnixNanos(UnixClock::now()), [self](const Status& status, int64_t frames) {
    asio::post(self->ws_.get_executor(), [self, status, frames] { self->OnClosed(status, frames); });
  });
}

void AgentSession::OnClosed(const Status& status, int64_t frames) {
  if (!status.ok()) {
    LogError("session_close_failed", "closing session " + std::to_string(session_.session_id) + ": " + status.message());
    return Fail(v1::Error::CODE_INTERNAL, "closing the session failed; retry later");
  }
  if (!session_.already_closed) {
    ++shared_.metrics.sessions_closed;
    acked_ = highest_seq_;
    QueueAck();
  }
  v1::ServerMessage m;
  m.mutable_session_closed()->set_session_id(static_cast<uint64_t>(session_.session_id));
  m.mutable_session_closed()->set_frame_count(static_cast<uint64_t>(frames));
  SendMessage(m);
  close_after_writes_ = true;
  CloseIfDrained(websocket::close_code::normal, "session closed");
}

// Sends an Error, then closes with a policy-violation code and the message.
void AgentSession::Fail(v1::Error::Code code, const std::string& message) {
  if (state_ == State::kClosed) return;
  state_ = State::kClosed;
  v1::ServerMessage m;
  m.mutable_error()->set_code(code);
  m.mutable_error()->set_message(message);
  SendMessage(m);
  close_after_writes_ = true;
  close_code_ = code == v1::Error::CODE_INTERNAL || code == v1::Error::CODE_OVERLOADED ? websocket::close_code::try_again_later
                                                                                        : websocket::close_code::policy_error;
  close_reason_ = message.substr(0, 120);  // a close reason holds at most 123 bytes
  CloseIfDrained(close_code_, close_reason_);
}

// One Ack in the queue at a time, carrying the latest acked seq when written.
void AgentSession::QueueAck() {
  if (ack_queued_) return;
  ack_queued_ = true;
  Enqueue(nullptr);
}

void AgentSession::Cut() {
  state_ = State::kClosed;
  beast::error_code ignored;
  beast::get_lowest_layer(ws_).socket().close(ignored);
}

void AgentSession::SendMessage(const v1::ServerMessage& m) {
  Enqueue(std::make_shared<const std::string>(m.SerializeAsString()));
}

void AgentSession::Enqueue(std::shared_ptr<const std::string> message) {
  if (queue_.size() >= shared_.options.write_queue_limit) {
    // A consumer this slow would hold unbounded memory: drop it.
    ++shared_.metrics.slow_agents_dropped;
    return Cut();
  }
  queue_.Push(std::move(message));
  if (queue_.StartWrite()) WriteFront();
}

void AgentSession::WriteFront() {
  if (!queue_.front()) {  // the Ack marker
    ack_queued_ = false;
    v1::ServerMessage m;
    m.mutable_ack()->set_up_to_seq(static_cast<uint64_t>(acked_));
    queue_.front() = std::make_shared<const std::string>(m.SerializeAsString());
  }
  ws_.async_write(asio::buffer(*queue_.front()), beast::bind_front_handler(&AgentSession::OnWrite, shared_from_this()));
}

void AgentSession::OnWrite(beast::error_code ec, size_t) {
  if (ec) return;  // the connection is gone: nothing more is written (the write stays in flight)
  queue_.Written();
  if (queue_.StartWrite()) return WriteFront();
  if (close_after_writes_) CloseIfDrained(close_code_, close_reason_);
}

void AgentSession::CloseIfDrained(websocket::close_code code, const std::string& reason) {
  close_code_ = code;
  close_reason_ = reason;
  if (!queue_.idle() || closing_) return;
  closing_ = true;
  ws_.async_close(websocket::close_reason(code, reason), [self = shared_from_this()](beast::error_code) {});
}

}  // namespace sonomap::net
