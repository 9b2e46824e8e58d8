// The uplink in one file (about 500 lines): the Beast connection and the
// store-and-forward state that owns it run on one thread, and the
// connection reports to that state alone.
#include "robot_agent/uplink/uplink.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/ssl/host_name_verification.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core/bind_handler.hpp>
#include <boost/beast/core.hpp>
#include <algorithm>
#include <openssl/x509.h>
#include <openssl/x509_vfy.h>
#include <chrono>
#include <cstdio>
#include <deque>
#include <mutex>
#include <optional>
#include <random>

#include "common/host_port.h"
#include "common/beast/web_socket.h"
#include "common/time.h"
#include "common/beast/tls_context.h"
#include "common/beast/write_queue.h"
#include "wire/sensor_conversions.h"

namespace sonomap::uplink {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;

// Silence on an open connection for this long means the link is dead.
constexpr std::chrono::seconds kLinkTimeout{10};

}  // namespace

Result<UplinkOptions> ParseServerUrl(const std::string& url) {
  const bool tls = url.rfind("wss://", 0) == 0;
  if (!tls && url.rfind("ws://", 0) != 0)
    return Status::Error("--server: expected ws://HOST:PORT or wss://HOST:PORT, got \"" + url + "\"");
  std::string rest = url.substr(tls ? 6 : 5);
  const auto slash = rest.find('/');
  if (slash != std::string::npos) {
    if (rest.substr(slash) != "/ws/agent" && rest.substr(slash) != "/")
      return Status::Error("--server: the agent endpoint is /ws/agent, got \"" + rest.substr(slash) + "\"");
    rest.resize(slash);
  }
  const auto host_port = ParseHostPort(rest);
  if (!host_port.ok()) return Status::Error("--server: expected ws://HOST:PORT or wss://HOST:PORT, got \"" + url + "\"");
  UplinkOptions o;
  o.tls = tls;
  o.host = host_port->host;
  o.port = host_port->port;
  return o;
}

// One WebSocket connection to the server, from resolve to close (as Beast's
// websocket_client_async: named handlers bound to shared_from_this()). It
// owns everything of that connection: the stream, the read buffer and the
// outbox. Once Close() has been called (the owner gave up on it) its
// handlers do nothing, so a completion of a dropped connection can never
// touch the state of the next one.
class Connection : public std::enable_shared_from_this<Connection> {
 public:
  struct Owner {
    virtual ~Owner() = default;
    virtual void OnConnected(Connection& c) = 0;
    virtual void OnMessage(Connection& c, const v1::ServerMessage& m) = 0;
    virtual void OnWritten(Connection& c) = 0;  // the outbox went empty
    virtual void OnLost(Connection& c, const std::string& reason) = 0;
    virtual void OnBadMessage(Connection& c) = 0;
    // The server answered the upgrade with 401 or 403, or its certificate is
    // not trusted: no retry will help.
    virtual void OnRefused(Connection& c, const std::string& reason) = 0;
  };

  // `tls` (owned by the Uplink): wss://; null: ws://. `site`: the Hello's,
  // also in the upgrade's URL (/ws/agent?site=SITE), by which a proxy in
  // front of several servers routes the connection (deploy/shards/).
  Connection(asio::io_context& io, const UplinkOptions& options, asio::ssl::context* tls, std::string token,
             const std::string& site, Owner& owner)
      : resolver_(io), ws_(net::MaybeTlsStream(io.get_executor(), tls)), options_(options), token_(std::move(token)),
        target_("/ws/agent?site=" + site), owner_(owner) {}

  void Start() {
    resolver_.async_resolve(options_.host, std::to_string(options_.port),
                            beast::bind_front_handler(&Connection::OnResolve, shared_from_this()));
  }
  void Send(std::string bytes) {
    if (closed_) return;
    outbox_.Push(std::move(bytes));
    if (connected_ && outbox_.StartWrite()) WriteFront();
  }
  bool idle() const { return outbox_.idle(); }
  // Ends the connection; nothing of it reaches the owner afterwards.
  void Close() {
    if (closed_) return;
    closed_ = true;
    beast::error_code ec;
    beast::get_lowest_layer(ws_).socket().close(ec);
    resolver_.cancel();
  }

 private:
  void OnResolve(beast::error_code ec, tcp::resolver::results_type results) {
    if (closed_) return;
    if (ec) return Lost("cannot resolve " + options_.host + ": " + ec.message());
    beast::get_lowest_layer(ws_).expires_after(std::chrono::seconds(10));
    beast::get_lowest_layer(ws_).async_connect(results, beast::bind_front_handler(&Connection::OnConnect, shared_from_this()));
  }
  void OnConnect(beast::error_code ec, const tcp::endpoint&) {
    if (closed_) return;
    if (ec) return Lost(ec.message());
    beast::get_lowest_layer(ws_).expires_never();
    beast::error_code nodelay_ec;  // frames go out as they are made
    beast::get_lowest_layer(ws_).socket().set_option(tcp::no_delay(true), nodelay_ec);
    if (!ws_.next_layer().is_tls()) return Upgrade();
    auto& tls = ws_.next_layer().tls();
    // SNI, and the certificate must name the host we asked for (not only be
    // signed by a trusted CA). What was wrong with it is kept for the error.
    if (!SSL_set_tlsext_host_name(tls.native_handle(), options_.host.c_str()))
      return Lost("TLS: cannot set the server name " + options_.host);
    tls.set_verify_callback([this, check = asio::ssl::host_name_verification(options_.host)](
                                bool preverified, asio::ssl::verify_context& ctx) mutable {
      const bool ok = check(preverified, ctx);
      if (!ok && verify_error_.empty()) {
        const int error = X509_STORE_CTX_get_error(ctx.native_handle());
        verify_error_ = error == X509_V_OK ? "it does not name " + options_.host
                                           : std::string(X509_verify_cert_error_string(error));
      }
      return ok;
    });
    beast::get_lowest_layer(ws_).expires_after(kLinkTimeout);
    tls.async_handshake(asio::ssl::stream_base::client,
                        beast::bind_front_handler(&Connection::OnTlsHandshake, shared_from_this()));
  }
  void OnTlsHandshake(beast::error_code ec) {
    if (closed_) return;
    beast::get_lowest_layer(ws_).expires_never();
    // A certificate we do not trust will not become trusted by retrying.
    if (!verify_error_.empty())
      return owner_.OnRefused(*this, "TLS: the server's certificate is not trusted: " + verify_error_ +
                                         (options_.ca_path.empty() ? " (give its CA with --ca FILE)" : " (--ca " + options_.ca_path + ")"));
    if (ec) return Lost("TLS handshake: " + ec.message());
    Upgrade();
  }
  void Upgrade() {
    // A link that dies silently (a cable pulled, a network cut: no reset
    // reaches us) must be noticed, or the agent waits on it for ever: pings
    // after 5 s of silence, and a connection silent for 10 s is lost (then
    // resumed from the spool like any other). Beast's client default has no
    // idle timeout; the container fault test found the hang.
    websocket::stream_base::timeout timeouts = websocket::stream_base::timeout::suggested(beast::role_type::client);
    timeouts.idle_timeout = kLinkTimeout;
    timeouts.keep_alive_pings = true;
    ws_.set_option(timeouts);
    ws_.set_option(net::AgentLinkCompression());
    ws_.binary(true);
    ws_.read_message_max(16 * 1024 * 1024);
    // The token goes on the upgrade as well as in the Hello: a server with
    // --auth lets only an authenticated upgrade send a Hello as large as a map.
    if (!token_.empty())
      ws_.set_option(websocket::stream_base::decorator([token = token_](websocket::request_type& req) {
        req.set(beast::http::field::authorization, "Bearer " + token);
      }));
    const bool v6 = options_.host.find(':') != std::string::npos;
    ws_.async_handshake(upgrade_response_, (v6 ? "[" + options_.host + "]" : options_.host) + ":" + std::to_string(options_.port), target_,
                        beast::bind_front_handler(&Connection::OnHandshake, shared_from_this()));
  }
  void OnHandshake(beast::error_code ec) {
    if (closed_) return;
    const unsigned status = upgrade_response_.result_int();
    if (ec == websocket::error::upgrade_declined && (status == 401 || status == 403))
      return owner_.OnRefused(*this, "server refused: " + DeclinedBecause(status));
    // A TLS server drops a plain-text upgrade without a word.
    if (ec == beast::http::error::end_of_stream && !ws_.next_layer().is_tls())
      return Lost("WebSocket handshake: " + ec.message() + " (if the server has --tls-cert, use wss://)");
    // Another answer (a proxy's 503 while the site's server is down, its 404
    // for a site it does not route) is said and tried again later.
    if (ec == websocket::error::upgrade_declined) return Lost("WebSocket handshake: HTTP " + std::to_string(status) + ": " + DeclinedBecause(status));
    if (ec) return Lost("WebSocket handshake: " + ec.message());
    connected_ = true;
    owner_.OnConnected(*this);
    if (!closed_) Read();
    if (!closed_ && outbox_.StartWrite()) WriteFront();
  }
  // What a declined upgrade's body says ({"error": "..."}, the server's or
  // its proxy's), else its HTTP status.
  std::string DeclinedBecause(unsigned status) const {
    const std::string& body = upgrade_response_.body();
    const auto key = body.find("\"error\":\"");
    const auto end = key == std::string::npos ? key : body.find('"', key + 9);
    return end == std::string::npos ? "HTTP " + std::to_string(status) : body.substr(key + 9, end - key - 9);
  }
  void Read() { ws_.async_read(in_, beast::bind_front_handler(&Connection::OnRead, shared_from_this())); }
  void OnRead(beast::error_code ec, size_t) {
    if (closed_) return;
    if (ec) return Lost(ec.message());
    v1::ServerMessage m;
    const bool ok = m.ParseFromArray(in_.data().data(), static_cast<int>(in_.size()));
    in_.consume(in_.size());
    if (!ok) return owner_.OnBadMessage(*this);
    owner_.OnMessage(*this, m);
    if (!closed_) Read();
  }
  void WriteFront() {
    ws_.async_write(asio::buffer(outbox_.front()), beast::bind_front_handler(&Connection::OnWrite, shared_from_this()));
  }
  void OnWrite(beast::error_code ec, size_t) {
    if (closed_ || ec) {
      outbox_.Abandon();  // what was not written is resent from the spool
      if (closed_) return;
      return Lost(ec.message());
    }
    outbox_.Written();
    if (outbox_.StartWrite()) return WriteFront();
    owner_.OnWritten(*this);
  }
  void Lost(const std::string& reason) {
    if (closed_) return;
    owner_.OnLost(*this, reason);
  }

  tcp::resolver resolver_;
  net::WebSocket ws_;
  std::string verify_error_;  // why the server's certificate was refused, if it was
  const UplinkOptions& options_;
  const std::string token_;
  const std::string target_;
  websocket::response_type upgrade_response_;
  Owner& owner_;
  beast::flat_buffer in_;
  net::WriteQueue<std::string> outbox_;
  bool connected_ = false, closed_ = false;
};

class Uplink::Impl : public Connection::Owner {
 public:
  Impl(const UplinkOptions& options, std::unique_ptr<asio::ssl::context> tls, std::unique_ptr<Spool> spool, v1::Hello hello,
       uint64_t session_id, uint64_t spooled)
      : options_(options), tls_(std::move(tls)), spool_(std::move(spool)), hello_(std::move(hello)), session_id_(session_id),
        resume_skip_up_to_(spooled), window_(options.window), timer_(io_), rng_(std::random_device{}()) {}

  void StartThread() {
    asio::post(io_, [this] { Connect(); });
    thread_ = std::thread([this] { io_.run(); });
  }

  ~Impl() override {
    asio::post(io_, [this] {
      stopped_ = true;
      timer_.cancel();
      if (connection_) connection_->Close();
      // Beast leaves the websocket's idle timer pending after its socket is
      // closed (it is cancelled only by its own expiry), which kept run()
      // going, and the agent from exiting, for kLinkTimeout after every
      // session. Nothing still queued matters now: the handlers left are
      // destroyed with io_ and release what they hold.
      io_.stop();
    });
    if (thread_.joinable()) thread_.join();
  }

  void Send(v1::Frame frame) {
    asio::post(io_, [this, frame = std::move(frame)] {
      const uint64_t seq = frame.seq();
      if (seq <= resume_skip_up_to_) {  // produced again after a restart: already spooled
        ++stats_.skipped;
        return;
      }
      int64_t last_sample_ns = 0;
      for (const auto& scan : frame.audio_scans()) last_sample_ns = std::max(last_sample_ns, scan.window_end_unix_ns());
      if (last_sample_ns > 0) captured_.emplace_back(seq, last_sample_ns);
      if (Status s = spool_->Append(seq, frame.SerializeAsString()); !s.ok()) return Fatal("spool: " + s.message());
      Pump();
    });
  }

  std::optional<std::string> failure() const {
    std::lock_guard<std::mutex> lock(failure_mutex_);
    return failure_;
  }

  Result<UplinkStats> Finish(uint64_t last_seq) {
    asio::post(io_, [this, last_seq] {
      finishing_ = true;
      last_seq_ = last_seq;
      MaybeEnd();
    });
    const std::string error = done_.get_future().get();
    if (!error.empty()) return Status::Error(error);
    return stats_;
  }

 private:
  // --- connection ---------------------------------------------------------
  void Connect() {
    if (stopped_ || finished_) return;
    welcomed_ = end_sent_ = false;
    connection_ = std::make_shared<Connection>(io_, options_, tls_.get(), hello_.token(), hello_.site(), *this);
    connection_->Start();
  }
  bool Current(const Connection& c) const { return connection_.get() == &c; }

  void OnConnected(Connection& c) override {
    if (!Current(c)) return;
    v1::AgentMessage m;
    *m.mutable_hello() = hello_;
    m.mutable_hello()->set_resume_session_id(session_id_);
    m.mutable_hello()->set_last_acked_seq(acked_);
    c.Send(m.SerializeAsString());
  }

  void OnRefused(Connection& c, const std::string& reason) override {
    if (Current(c)) Fatal(reason);
  }

  void OnBadMessage(Connection& c) override {
    if (Current(c)) Fatal("the server sent something that is not a sonomap.v1.ServerMessage");
  }

  void OnLost(Connection& c, const std::string& reason) override {
    if (Current(c)) Retry(reason);
  }

  void OnWritten(Connection& c) override {
    if (Current(c)) Pump();
  }

  void OnMessage(Connection& c, const v1::ServerMessage& m) override {
    if (!Current(c)) return;
    if (m.has_welcome()) {
      welcomed_ = true;
      unreachable_since_.reset();
      if (session_id_ != 0 && m.welcome().session_id() != session_id_) return Fatal("the server resumed another session");
      session_id_ = m.welcome().session_id();
      if (m.welcome().max_frames_in_flight() > 0)
        window_ = static_cast<int>(std::min<uint32_t>(m.welcome().max_frames_in_flight(), 65536));
      if (Status s = spool_->Set("session_id", std::to_string(session_id_)); !s.ok()) return Fatal("spool: " + s.message());
      OnAck(m.welcome().last_durable_seq());
      // Resend everything sent but not durable.
      if (highest_sent_ > acked_) stats_.retransmitted += highest_sent_ - acked_;
      next_ = acked_ + 1;
      Pump();
      MaybeEnd();  // a connection lost after the last ack still ends the session
    } else if (m.has_ack()) {
      OnAck(m.ack().up_to_seq());
      Pump();
      MaybeEnd();
    } else if (m.has_session_closed()) {
      stats_.session_id = m.session_closed().session_id();
      stats_.frame_count = m.session_closed().frame_count();
      (void)spool_->Clear();  // the session is complete on the server
      finished_ = true;
      connection_->Close();
      done_.set_value("");
    } else if (m.has_error()) {
      const auto code = m.error().code();
      if (code == v1::Error::CODE_OVERLOADED || code == v1::Error::CODE_INTERNAL)
        return Retry("the server is in trouble: " + m.error().message());
      return Fatal("server refused: " + m.error().message());
    }
  }

  void OnAck(uint64_t up_to) {
    if (up_to <= acked_) return;
    const int64_t now_ns = ToUnixNanos(UnixClock::now());
    while (!captured_.empty() && captured_.front().first <= up_to) {
      stats_.capture_to_ack_s.push_back(static_cast<double>(now_ns - captured_.front().second) * 1e-9);
      captured_.pop_front();
    }
    stats_.acked += up_to - acked_;
    acked_ = up_to;
    attempts_ = 0;  // progress: the next failure starts the backoff afresh
    if (Status s = spool_->AckUpTo(up_to); !s.ok()) Fatal("spool: " + s.message());
  }

  // --- sending ------------------------------------------------------------
  void Pump() {
    if (!welcomed_ || !connection_ || !connection_->idle()) return;
    const uint64_t in_flight = next_ > acked_ + 1 ? next_ - acked_ - 1 : 0;
    if (in_flight >= static_cast<uint64_t>(window_)) return;
    auto batch = spool_->After(next_ - 1, static_cast<size_t>(window_) - in_flight);
    if (!batch.ok()) return Fatal("spool: " + batch.message());
    for (auto& [seq, bytes] : *batch) {
      v1::AgentMessage m;
      if (!m.mutable_frame()->ParseFromString(bytes)) return Fatal("spool: corrupt frame " + std::to_string(seq));
      connection_->Send(m.SerializeAsString());
      next_ = seq + 1;
      highest_sent_ = std::max(highest_sent_, seq);
      ++stats_.sent;
    }
  }

  void MaybeEnd() {
    if (!finishing_ || end_sent_ || !welcomed_ || acked_ < last_seq_) return;
    end_sent_ = true;
    v1::AgentMessage m;
    m.mutable_end_session()->set_last_seq(last_seq_);
    connection_->Send(m.SerializeAsString());
  }

  // --- failure ------------------------------------------------------------
  void Retry(const std::string& reason) {
    if (stopped_ || finished_) return;
    connection_->Close();  // its handlers still pending now do nothing
    connection_.reset();
    welcomed_ = false;
    ++stats_.reconnects;
    // Exponential backoff with full jitter: uniform in [0, min(max, 0.1 * 2^n)].
    const double cap = std::min(options_.max_backoff_s, 0.1 * std::pow(2.0, std::min(attempts_++, 10)));
    double wait = std::uniform_real_distribution<double>(0.0, cap)(rng_);
    // Every failed attempt says why, on stderr (not progress: --quiet keeps it).
    const uint64_t last = HighestSpooled(), spooled = last > acked_ ? last - acked_ : 0;
    const auto now = std::chrono::steady_clock::now();
    if (!unreachable_since_) unreachable_since_ = now;
    const double unreachable_s = std::chrono::duration<double>(now - *unreachable_since_).count();
    if (options_.give_up_after_s > 0 && unreachable_s >= options_.give_up_after_s) {
      char buf[96];
      std::snprintf(buf, sizeof buf, "server unreachable for %.0f s (--give-up-after %g); ", unreachable_s,
                    options_.give_up_after_s);
      return Fatal(buf + reason + "; " + std::to_string(spooled) + " frames stay in the spool " + options_.spool_path +
                   " and go on the next run");
    }
    if (options_.give_up_after_s > 0) wait = std::min(wait, options_.give_up_after_s - unreachable_s);
    std::fprintf(stderr, "server unreachable (%s), retrying in %.1f s; %llu frames spooled\n", reason.c_str(), wait,
                 static_cast<unsigned long long>(spooled));
    timer_.expires_after(std::chrono::microseconds(static_cast<int64_t>(wait * 1e6)));
    timer_.async_wait([this](beast::error_code ec) {
      if (!ec) Connect();
    });
  }
  uint64_t HighestSpooled() {
    auto last = spool_->LastSeq();
    return last.ok() ? *last : 0;
  }

  void Fatal(const std::string& message) {
    if (finished_) return;
    finished_ = true;
    {
      std::lock_guard<std::mutex> lock(failure_mutex_);
      failure_ = message;
    }
    if (connection_) connection_->Close();
    done_.set_value(message);
  }

  const UplinkOptions options_;
  std::unique_ptr<asio::ssl::context> tls_;  // wss://; null: ws://
  std::unique_ptr<Spool> spool_;
  v1::Hello hello_;
  uint64_t session_id_;
  uint64_t resume_skip_up_to_;
  int window_;  // frames in flight; the server's Welcome may set it
  asio::io_context io_;
  std::shared_ptr<Connection> connection_;  // the current one; null while waiting to retry
  asio::steady_timer timer_;
  std::mt19937_64 rng_;
  std::thread thread_;
  std::promise<std::string> done_;
  UplinkStats stats_;
  std::deque<std::pair<uint64_t, int64_t>> captured_;  // (seq, its last sample's time, ns) until acknowledged
  uint64_t acked_ = 0, next_ = 1, highest_sent_ = 0, last_seq_ = 0;
  int attempts_ = 0;
  std::optional<std::chrono::steady_clock::time_point> unreachable_since_;  // reset by a Welcome
  mutable std::mutex failure_mutex_;
  std::optional<std::string> failure_;  // read by the producer thread
  bool welcomed_ = false, finishing_ = false, end_sent_ = false;
  bool finished_ = false, stopped_ = false;
};

Status UplinkSink::Write(const sensor::Frame& frame) {
  if (auto failure = uplink_->failure()) return Status::Error(*failure);
  uplink_->Send(sensor::ToProto(frame));
  return OkStatus();
}

Status UplinkSink::Finish(uint64_t last_seq) {
  auto stats = uplink_->Finish(last_seq);
  if (!stats.ok()) return stats.status();
  stats_ = *stats;
  return OkStatus();
}

Uplink::Uplink(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Uplink::~Uplink() = default;

Result<std::unique_ptr<Uplink>> Uplink::Start(const UplinkOptions& options, const v1::Hello& hello) {
  if (options.spool_path.empty()) return Status::Error("--spool: a spool file is required");
  std::unique_ptr<asio::ssl::context> tls;
  if (options.tls) {
    auto context = net::ClientTlsContext(options.ca_path);
    if (!context.ok()) return context.status();
    tls = std::move(context).value();
  } else if (!options.ca_path.empty()) {
    return Status::Error("--ca is for wss:// servers; --server is ws://");
  }
  auto spool = Spool::Open(options.spool_path);
  if (!spool.ok()) return spool.status();
  v1::Hello session_hello = hello;
  uint64_t session_id = 0, spooled = 0;
  auto stored = (*spool)->Get("hello");
  if (!stored.ok()) return stored.status();
  if (*stored) {
    v1::Hello previous;
    if (!previous.ParseFromString(**stored))
      return Status::Error("--spool " + options.spool_path + ": corrupt spool: its Hello does not parse");
    if (previous.site() != hello.site() || previous.robot_id() != hello.robot_id())
      return Status::Error("--spool " + options.spool_path + ": holds an unfinished session of robot \"" +
                           previous.robot_id() + "\" at site \"" + previous.site() + "\"; use another spool");
    session_hello = previous;  // the session's own Hello (its start time, its map)
    session_hello.set_token(hello.token());
    auto id = (*spool)->GetNumber("session_id");
    if (!id.ok()) return id.status();
    session_id = *id;
    auto last = (*spool)->LastSeq();
    if (!last.ok()) return last.status();
    spooled = *last;
  } else {
    v1::Hello to_store = hello;
    to_store.clear_token();  // never on disk
    if (Status s = (*spool)->Set("hello", to_store.SerializeAsString()); !s.ok()) return s;
  }
  auto impl = std::make_unique<Impl>(options, std::move(tls), std::move(spool).value(), session_hello, session_id, spooled);
  impl->StartThread();
  return std::unique_ptr<Uplink>(new Uplink(std::move(impl)));
}

void Uplink::Send(v1::Frame frame) { impl_->Send(std::move(frame)); }
Result<UplinkStats> Uplink::Finish(uint64_t last_seq) { return impl_->Finish(last_seq); }
std::optional<std::string> Uplink::failure() const { return impl_->failure(); }

}  // namespace sonomap::uplink
