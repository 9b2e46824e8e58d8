#include "server/net/server.h"

#include <boost/asio/signal_set.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/version.hpp>
#include <boost/beast/websocket.hpp>
#include <cstring>
#include <deque>
#include <limits>

#include "common/time.h"

#include "common/version.h"

namespace sonomap::net {

// What every session reads; owned by the Server.
struct Shared {
  const ServerOptions& options;
  const Auth& auth;
  api::RestApi& rest;
  api::Metrics& metrics;
  ingest::IngestService& ingest;
};

namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;

// One agent on /ws/agent: binary messages, one AgentMessage each way per
// WebSocket message. Everything runs on the connection's strand; the writer
// thread's callbacks are posted back to it. A protocol error sends an Error
// and closes the socket with a reason.
class AgentSession : public std::enable_shared_from_this<AgentSession> {
 public:
  AgentSession(tcp::socket socket, const Shared& shared) : ws_(std::move(socket)), shared_(shared) {
    ++shared_.metrics.connections;
  }
  ~AgentSession() { --shared_.metrics.connections; }

  void Run(http::request<http::string_body> request) {
    // Small messages (acks) must not wait for Nagle's algorithm (+40 ms with delayed ACKs).
    beast::error_code ec;
    beast::get_lowest_layer(ws_).socket().set_option(tcp::no_delay(true), ec);
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.read_message_max(shared_.options.message_limit);
    ws_.binary(true);
    ws_.async_accept(request, beast::bind_front_handler(&AgentSession::OnAccept, shared_from_this()));
  }

 private:
  enum class State { kAwaitHello, kOpening, kOpen, kClosing, kClosed };

  void OnAccept(beast::error_code ec) {
    if (!ec) Read();
  }

  void Read() {
    ws_.async_read(buffer_, beast::bind_front_handler(&AgentSession::OnRead, shared_from_this()));
  }

  void OnRead(beast::error_code ec, size_t) {
    if (ec == websocket::error::message_too_big) {
      // Beast has already failed the connection with close code 1009 (too big).
      ++shared_.metrics.bad_messages;
      state_ = State::kClosed;
      return;
    }
    if (ec) return;  // closed, reset or timed out: the session stays open for a resume
    v1::AgentMessage message;
    const bool parsed = ws_.got_binary() && message.ParseFromArray(buffer_.data().data(), static_cast<int>(buffer_.size()));
    buffer_.consume(buffer_.size());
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

  void OnHello(const v1::Hello& hello) {
    if (state_ != State::kAwaitHello) {
      ++shared_.metrics.bad_messages;
      return Fail(v1::Error::CODE_BAD_MESSAGE, "a second Hello in one connection");
    }
    const auto who = shared_.auth.Check(hello.token());
    if (!who || who->role == Role::kViewer || (who->role == Role::kAgent && who->robot_id != hello.robot_id())) {
      ++shared_.metrics.auth_failures;
      return Fail(v1::Error::CODE_UNAUTHENTICATED, who ? "this token may not speak for robot \"" + hello.robot_id() + "\""
                                                       : "token refused");
    }
    state_ = State::kOpening;
    auto self = shared_from_this();
    shared_.ingest.Open(hello, [self](const ingest::OpenedSession* opened, const ingest::SessionError* error) {
      std::optional<ingest::OpenedSession> copy;
      if (opened) copy = *opened;
      std::optional<ingest::SessionError> err;
      if (error) err = *error;
      asio::post(self->ws_.get_executor(), [self, copy = std::move(copy), err = std::move(err)] { self->OnOpened(copy, err); });
    });
  }

  void OnOpened(const std::optional<ingest::OpenedSession>& opened, const std::optional<ingest::SessionError>& error) {
    if (state_ != State::kOpening) return;
    if (!opened) {
      const auto code = static_cast<size_t>(error->code);
      if (code < shared_.metrics.sessions_refused.size()) ++shared_.metrics.sessions_refused[code];
      return Fail(error->code, error->message);
    }
    session_ = *opened;
    state_ = State::kOpen;
    highest_seq_ = acked_ = session_.last_durable_seq;
    last_time_ = session_.last_time_unix_ns;
    ++shared_.metrics.sessions_opened;
    v1::ServerMessage m;
    auto& w = *m.mutable_welcome();
    w.set_session_id(static_cast<uint64_t>(session_.session_id));
    w.set_last_durable_seq(static_cast<uint64_t>(session_.last_durable_seq));
    w.set_max_frames_in_flight(256);
    Send(m);
  }

  void OnFrame(v1::Frame frame) {
    ++shared_.metrics.frames_received;
    if (state_ != State::kOpen) {
      ++shared_.metrics.bad_messages;
      return Fail(v1::Error::CODE_BAD_MESSAGE, state_ == State::kOpening ? "a Frame before the Welcome" : "a Frame before Hello");
    }
    const int64_t seq = static_cast<int64_t>(frame.seq());
    if (seq > 0 && seq <= highest_seq_) {  // seen already: durable or on its way
      ++shared_.metrics.frames_duplicated;
      if (seq <= acked_) QueueAck();
      return;
    }
    if (seq != highest_seq_ + 1 && highest_seq_ != 0) {
      ++shared_.metrics.frames_rejected;
      return Fail(v1::Error::CODE_INVALID_FRAME, "frame " + std::to_string(seq) + ": expected seq " + std::to_string(highest_seq_ + 1));
    }
    if (const Status s = ingest::ValidateFrame(frame, session_.shape, last_time_); !s.ok()) {
      ++shared_.metrics.frames_rejected;
      return Fail(v1::Error::CODE_INVALID_FRAME, s.message());
    }
    highest_seq_ = seq;
    last_time_ = frame.time_unix_ns();
    const auto received = std::chrono::steady_clock::now();
    auto self = shared_from_this();
    const bool queued = shared_.ingest.writer().Submit(
        {session_.session_id, seq, frame.time_unix_ns(), ToUnixNanos(UnixClock::now()), frame.SerializeAsString()},
        [self, seq, received](const Status& status, bool stored) {
          asio::post(self->ws_.get_executor(), [self, seq, received, status, stored] { self->OnCommitted(seq, received, status, stored); });
        });
    if (!queued) Fail(v1::Error::CODE_OVERLOADED, "the server cannot keep up; retry later");
  }

  void OnCommitted(int64_t seq, std::chrono::steady_clock::time_point received, const Status& status, bool stored) {
    if (!status.ok()) return Fail(v1::Error::CODE_INTERNAL, "storing frame " + std::to_string(seq) + " failed: " + status.message());
    (stored ? shared_.metrics.frames_stored : shared_.metrics.frames_duplicated)++;
    shared_.metrics.ObserveIngestLatency(std::chrono::duration<double>(std::chrono::steady_clock::now() - received).count());
    acked_ = std::max(acked_, seq);
    QueueAck();
  }

  void OnEnd(const v1::EndSession&) {
    if (state_ != State::kOpen) {
      ++shared_.metrics.bad_messages;
      return Fail(v1::Error::CODE_BAD_MESSAGE, "EndSession before Hello");
    }
    state_ = State::kClosing;
    auto self = shared_from_this();
    // Posted behind every frame submitted so far: they are all durable when it runs.
    shared_.ingest.Close(session_.session_id, ToUnixNanos(UnixClock::now()), [self](const Status& status, int64_t frames) {
      asio::post(self->ws_.get_executor(), [self, status, frames] {
        if (!status.ok()) return self->Fail(v1::Error::CODE_INTERNAL, status.message());
        ++self->shared_.metrics.sessions_closed;
        self->acked_ = self->highest_seq_;
        self->QueueAck();
        v1::ServerMessage m;
        m.mutable_session_closed()->set_session_id(static_cast<uint64_t>(self->session_.session_id));
        m.mutable_session_closed()->set_frame_count(static_cast<uint64_t>(frames));
        self->Send(m);
        self->close_after_writes_ = true;
        self->CloseIfDrained(websocket::close_code::normal, "session closed");
      });
    });
  }

  // Sends an Error, then closes with a policy-violation code and the message.
  void Fail(v1::Error::Code code, const std::string& message) {
    if (state_ == State::kClosed) return;
    state_ = State::kClosed;
    v1::ServerMessage m;
    m.mutable_error()->set_code(code);
    m.mutable_error()->set_message(message);
    Send(m);
    close_after_writes_ = true;
    close_code_ = code == v1::Error::CODE_INTERNAL || code == v1::Error::CODE_OVERLOADED ? websocket::close_code::try_again_later
                                                                                          : websocket::close_code::policy_error;
    close_reason_ = message.substr(0, 120);  // a close reason holds at most 123 bytes
    CloseIfDrained(close_code_, close_reason_);
  }

  // One Ack in the queue at a time, carrying the latest acked seq when written.
  void QueueAck() {
    if (ack_queued_) return;
    ack_queued_ = true;
    Enqueue(nullptr);
  }

  void Send(const v1::ServerMessage& m) { Enqueue(std::make_shared<const std::string>(m.SerializeAsString())); }

  void Enqueue(std::shared_ptr<const std::string> message) {
    if (queue_.size() >= shared_.options.write_queue_limit) {
      // A consumer this slow would hold unbounded memory: drop it.
      ++shared_.metrics.slow_agents_dropped;
      beast::error_code ec;
      beast::get_lowest_layer(ws_).socket().close(ec);
      state_ = State::kClosed;
      return;
    }
    queue_.push_back(std::move(message));
    if (queue_.size() == 1) WriteFront();
  }

  void WriteFront() {
    if (!queue_.front()) {  // the Ack marker
      ack_queued_ = false;
      v1::ServerMessage m;
      m.mutable_ack()->set_up_to_seq(static_cast<uint64_t>(acked_));
      queue_.front() = std::make_shared<const std::string>(m.SerializeAsString());
    }
    ws_.async_write(asio::buffer(*queue_.front()), beast::bind_front_handler(&AgentSession::OnWrite, shared_from_this()));
  }

  void OnWrite(beast::error_code ec, size_t) {
    if (ec) return;
    queue_.pop_front();
    if (!queue_.empty()) return WriteFront();
    if (close_after_writes_) CloseIfDrained(close_code_, close_reason_);
  }

  void CloseIfDrained(websocket::close_code code, const std::string& reason) {
    close_code_ = code;
    close_reason_ = reason;
    if (!queue_.empty() || closing_) return;
    closing_ = true;
    ws_.async_close(websocket::close_reason(code, reason), [self = shared_from_this()](beast::error_code) {});
  }

  websocket::stream<beast::tcp_stream> ws_;
  const Shared& shared_;
  beast::flat_buffer buffer_;
  std::deque<std::shared_ptr<const std::string>> queue_;
  State state_ = State::kAwaitHello;
  ingest::OpenedSession session_;
  int64_t highest_seq_ = 0, acked_ = 0;
  int64_t last_time_ = std::numeric_limits<int64_t>::min();
  bool ack_queued_ = false, close_after_writes_ = false, closing_ = false;
  websocket::close_code close_code_ = websocket::close_code::normal;
  std::string close_reason_;
};

// One HTTP connection. Requests are read one at a time and answered in order;
// everything runs on the connection's strand. Errors end the connection
// quietly (nothing throws out of a handler).
class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(tcp::socket socket, const Shared& shared)
      : stream_(std::move(socket)), shared_(shared), options_(shared.options), auth_(shared.auth), rest_(shared.rest),
        metrics_(shared.metrics) {
    ++metrics_.connections;
  }
  ~HttpSession() { --metrics_.connections; }

  void Start() {
    asio::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::Read, shared_from_this()));
  }

 private:
  void Read() {
    parser_.emplace();
    parser_->body_limit(options_.body_limit);
    stream_.expires_after(std::chrono::seconds(options_.timeout_s));
    http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::OnRead, shared_from_this()));
  }

  void OnRead(beast::error_code ec, size_t) {
    if (ec == http::error::end_of_stream) return Close();
    if (ec == http::error::body_limit) return Respond(Reply(413, "{\"error\": \"request body too large\"}\n", "application/json"));
    if (ec) return;  // timeout, reset, malformed: drop the connection
    ++metrics_.http_requests;
    const auto& req = parser_->get();
    if (websocket::is_upgrade(req)) {
      if (req.target() != "/ws/agent") return Respond(Reply(404, "{\"error\": \"no WebSocket endpoint here; agents use /ws/agent\"}\n", "application/json"));
      // The agent authenticates in its Hello; the connection becomes an agent session.
      stream_.expires_never();
      std::make_shared<AgentSession>(stream_.release_socket(), shared_)->Run(parser_->release());
      return;
    }
    // Viewers and admins may read; with --auth a bearer token is required.
    if (auth_.enabled()) {
      std::string token;
      const auto h = req[http::field::authorization];
      if (h.starts_with("Bearer ")) token = std::string(h.substr(7));
      const auto who = auth_.Check(token);
      if (!who || who->role == Role::kAgent) {
        ++metrics_.auth_failures;
        return Respond(Reply(401, "{\"error\": \"a viewer or admin token is required\"}\n", "application/json"));
      }
    }
    const std::string target(req.target());
    if (!options_.web_root.empty() && target.rfind("/api/", 0) != 0 && target != "/metrics") return ServeFile(req.method(), target);
    const api::RestResponse r = rest_.Handle(std::string(req.method_string()), target);
    Respond(Reply(r.status, r.body, r.content_type));
  }

  // A static file under --web; "/" is index.html. Paths with ".." or "%"
  // escapes are refused, so nothing outside the folder is reachable.
  void ServeFile(http::verb method, const std::string& target) {
    if (method != http::verb::get && method != http::verb::head)
      return Respond(Reply(405, "{\"error\": \"only GET\"}\n", "application/json"));
    std::string path = target.substr(0, target.find('?'));
    if (path.find("..") != std::string::npos || path.find('%') != std::string::npos || path.find('\\') != std::string::npos)
      return Respond(Reply(400, "{\"error\": \"bad path\"}\n", "application/json"));
    if (path.empty() || path.back() == '/') path += "index.html";
    const std::string full = options_.web_root + path;
    beast::error_code ec;
    http::file_body::value_type body;
    body.open(full.c_str(), beast::file_mode::scan, ec);
    if (ec) return Respond(Reply(404, "{\"error\": \"no such file: " + path + "\"}\n", "application/json"));
    static const std::pair<const char*, const char*> kTypes[] = {
        {".html", "text/html"}, {".js", "text/javascript"}, {".css", "text/css"}, {".json", "application/json"},
        {".png", "image/png"}, {".svg", "image/svg+xml"}, {".wasm", "application/wasm"}};
    std::string type = "application/octet-stream";
    for (const auto& [ext, t] : kTypes)
      if (path.size() >= std::strlen(ext) && path.compare(path.size() - std::strlen(ext), std::string::npos, ext) == 0) type = t;
    auto res = std::make_shared<http::response<http::file_body>>(http::status::ok, 11);
    res->set(http::field::server, std::string("sonomap-server/") + kVersion);
    res->set(http::field::content_type, type);
    res->keep_alive(parser_->get().keep_alive());
    res->body() = std::move(body);
    res->prepare_payload();
    file_response_ = res;
    http::async_write(stream_, *res, beast::bind_front_handler(&HttpSession::OnWrite, shared_from_this(), res->keep_alive()));
  }

  http::response<http::string_body> Reply(int status, std::string body, const std::string& type) {
    http::response<http::string_body> res{static_cast<http::status>(status), 11};
    res.set(http::field::server, std::string("sonomap-server/") + kVersion);
    res.set(http::field::content_type, type);
    res.keep_alive(parser_ && parser_->is_header_done() ? parser_->get().keep_alive() : false);
    res.body() = std::move(body);
    res.prepare_payload();
    return res;
  }

  void Respond(http::response<http::string_body> res) {
    response_ = std::make_shared<http::response<http::string_body>>(std::move(res));
    http::async_write(stream_, *response_, beast::bind_front_handler(&HttpSession::OnWrite, shared_from_this(), response_->keep_alive()));
  }

  void OnWrite(bool keep_alive, beast::error_code ec, size_t) {
    if (ec) return;
    if (!keep_alive) return Close();
    Read();
  }

  void Close() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
  }

  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::shared_ptr<http::response<http::string_body>> response_;
  std::shared_ptr<http::response<http::file_body>> file_response_;
  const Shared& shared_;
  const ServerOptions& options_;
  const Auth& auth_;
  api::RestApi& rest_;
  api::Metrics& metrics_;
};

}  // namespace

class Server::Listener : public std::enable_shared_from_this<Server::Listener> {
 public:
  Listener(Server& server) : server_(server), acceptor_(asio::make_strand(server.io_)) {}

  Result<uint16_t> Bind() {
    beast::error_code ec;
    const auto address = asio::ip::make_address(server_.options_.host == "localhost" ? "127.0.0.1" : server_.options_.host, ec);
    if (ec) return Status::Error("--listen: \"" + server_.options_.host + "\" is not an IP address");
    const tcp::endpoint endpoint(address, server_.options_.port);
    acceptor_.open(endpoint.protocol(), ec);
    if (!ec) acceptor_.set_option(asio::socket_base::reuse_address(true), ec);
    if (!ec) acceptor_.bind(endpoint, ec);
    if (!ec) acceptor_.listen(asio::socket_base::max_listen_connections, ec);
    if (ec) return Status::Error("--listen " + server_.options_.host + ":" + std::to_string(server_.options_.port) + ": " + ec.message());
    return acceptor_.local_endpoint().port();
  }
  void Accept() {
    acceptor_.async_accept(asio::make_strand(server_.io_), beast::bind_front_handler(&Listener::OnAccept, shared_from_this()));
  }
  void Close() {
    asio::post(acceptor_.get_executor(), [self = shared_from_this()] {
      beast::error_code ec;
      self->acceptor_.close(ec);
    });
  }

 private:
  void OnAccept(beast::error_code ec, tcp::socket socket) {
    if (ec == asio::error::operation_aborted || !acceptor_.is_open()) return;
    if (!ec)
      std::make_shared<HttpSession>(std::move(socket), *server_.shared_)->Start();
    Accept();
  }
  Server& server_;
  tcp::acceptor acceptor_;
};

bool IsLoopback(const std::string& host) {
  if (host == "localhost") return true;
  beast::error_code ec;
  const auto a = asio::ip::make_address(host, ec);
  return !ec && a.is_loopback();
}

Server::Server(ServerOptions options, Auth auth, api::RestApi& rest, api::Metrics& metrics, ingest::IngestService& ingest)
    : options_(std::move(options)),
      auth_(std::move(auth)),
      rest_(rest),
      metrics_(metrics),
      ingest_(ingest),
      io_(options_.threads),
      shared_(std::make_unique<Shared>(Shared{options_, auth_, rest_, metrics_, ingest_})) {}

Server::~Server() = default;

Result<uint16_t> Server::Bind() {
  listener_ = std::make_shared<Listener>(*this);
  return listener_->Bind();
}

void Server::Run() {
  asio::signal_set signals(io_, SIGINT, SIGTERM);
  signals.async_wait([this](beast::error_code, int) { Stop(); });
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
