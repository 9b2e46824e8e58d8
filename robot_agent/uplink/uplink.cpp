#include "robot_agent/uplink/uplink.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <charconv>
#include <deque>
#include <random>

#include "sensor/proto_conversions.h"

namespace sonomap::uplink {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;

}  // namespace

Result<UplinkOptions> ParseServerUrl(const std::string& url) {
  const std::string prefix = "ws://";
  if (url.rfind(prefix, 0) != 0) return Status::Error("--server: expected ws://HOST:PORT, got \"" + url + "\"");
  std::string rest = url.substr(prefix.size());
  const auto slash = rest.find('/');
  if (slash != std::string::npos) {
    if (rest.substr(slash) != "/ws/agent" && rest.substr(slash) != "/")
      return Status::Error("--server: the agent endpoint is /ws/agent, got \"" + rest.substr(slash) + "\"");
    rest.resize(slash);
  }
  const auto colon = rest.rfind(':');
  unsigned port = 0;
  if (colon == std::string::npos || colon == 0 ||
      std::from_chars(rest.data() + colon + 1, rest.data() + rest.size(), port).ec != std::errc() || port == 0 || port > 65535)
    return Status::Error("--server: expected ws://HOST:PORT, got \"" + url + "\"");
  UplinkOptions o;
  o.host = rest.substr(0, colon);
  o.port = static_cast<uint16_t>(port);
  return o;
}

class Uplink::Impl {
 public:
  Impl(const UplinkOptions& options, std::unique_ptr<Spool> spool, v1::Hello hello, uint64_t session_id, uint64_t spooled)
      : options_(options), spool_(std::move(spool)), hello_(std::move(hello)), session_id_(session_id),
        resume_skip_up_to_(spooled), timer_(io_), rng_(std::random_device{}()) {}

  void StartThread() {
    asio::post(io_, [this] { Connect(); });
    thread_ = std::thread([this] { io_.run(); });
  }

  ~Impl() {
    asio::post(io_, [this] {
      stopped_ = true;
      timer_.cancel();
      if (ws_) {
        beast::error_code ec;
        beast::get_lowest_layer(*ws_).socket().close(ec);
      }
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
      if (Status s = spool_->Append(seq, frame.SerializeAsString()); !s.ok()) return Fatal("spool: " + s.message());
      Pump();
    });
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
    ws_ = std::make_unique<websocket::stream<beast::tcp_stream>>(io_);
    connected_ = welcomed_ = writing_ = end_sent_ = false;
    auto resolver = std::make_shared<tcp::resolver>(io_);
    resolver->async_resolve(options_.host, std::to_string(options_.port),
                            [this, resolver](beast::error_code ec, tcp::resolver::results_type results) {
                              if (ec) return Retry();
                              beast::get_lowest_layer(*ws_).expires_after(std::chrono::seconds(10));
                              beast::get_lowest_layer(*ws_).async_connect(results, [this](beast::error_code ec2, const tcp::endpoint&) {
                                if (ec2) return Retry();
                                beast::get_lowest_layer(*ws_).expires_never();
                                beast::error_code nodelay_ec;  // frames go out as they are made
                                beast::get_lowest_layer(*ws_).socket().set_option(tcp::no_delay(true), nodelay_ec);
                                ws_->set_option(websocket::stream_base::timeout::suggested(beast::role_type::client));
                                ws_->binary(true);
                                ws_->read_message_max(16 * 1024 * 1024);
                                ws_->async_handshake(options_.host, "/ws/agent", [this](beast::error_code ec3) {
                                  if (ec3) return Retry();
                                  connected_ = true;
                                  SendHello();
                                  Read();
                                });
                              });
                            });
  }

  void SendHello() {
    v1::AgentMessage m;
    *m.mutable_hello() = hello_;
    m.mutable_hello()->set_resume_session_id(session_id_);
    m.mutable_hello()->set_last_acked_seq(acked_);
    outbox_.push_back(m.SerializeAsString());
    Write();
  }

  void Read() {
    ws_->async_read(in_, [this](beast::error_code ec, size_t) {
      if (ec) return Retry();
      v1::ServerMessage m;
      const bool ok = m.ParseFromArray(in_.data().data(), static_cast<int>(in_.size()));
      in_.consume(in_.size());
      if (!ok) return Fatal("the server sent something that is not a sonomap.v1.ServerMessage");
      OnMessage(m);
      if (connected_) Read();
    });
  }

  void OnMessage(const v1::ServerMessage& m) {
    if (m.has_welcome()) {
      welcomed_ = true;
      attempts_ = 0;
      if (session_id_ != 0 && m.welcome().session_id() != session_id_) return Fatal("the server resumed another session");
      session_id_ = m.welcome().session_id();
      if (Status s = spool_->Set("session_id", std::to_string(session_id_)); !s.ok()) return Fatal("spool: " + s.message());
      OnAck(m.welcome().last_durable_seq());
      // Resend everything sent but not durable.
      if (highest_sent_ > acked_) stats_.retransmitted += highest_sent_ - acked_;
      next_ = acked_ + 1;
      Pump();
    } else if (m.has_ack()) {
      OnAck(m.ack().up_to_seq());
      Pump();
      MaybeEnd();
    } else if (m.has_session_closed()) {
      stats_.session_id = m.session_closed().session_id();
      stats_.frame_count = m.session_closed().frame_count();
      (void)spool_->Clear();  // the session is complete on the server
      finished_ = true;
      connected_ = false;
      beast::error_code ec;
      beast::get_lowest_layer(*ws_).socket().close(ec);
      done_.set_value("");
    } else if (m.has_error()) {
      const auto code = m.error().code();
      if (code == v1::Error::CODE_OVERLOADED || code == v1::Error::CODE_INTERNAL) return Retry();
      return Fatal("server refused: " + m.error().message());
    }
  }

  void OnAck(uint64_t up_to) {
    if (up_to <= acked_) return;
    stats_.acked += up_to - acked_;
    acked_ = up_to;
    if (Status s = spool_->AckUpTo(up_to); !s.ok()) Fatal("spool: " + s.message());
  }

  // --- sending ------------------------------------------------------------
  void Pump() {
    if (!welcomed_ || writing_ || !outbox_.empty()) return Write();
    const uint64_t in_flight = next_ > acked_ + 1 ? next_ - acked_ - 1 : 0;
    if (in_flight >= static_cast<uint64_t>(options_.window)) return;
    auto batch = spool_->After(next_ - 1, static_cast<size_t>(options_.window) - in_flight);
    if (!batch.ok()) return Fatal("spool: " + batch.message());
    for (auto& [seq, bytes] : *batch) {
      v1::AgentMessage m;
      m.mutable_frame()->ParseFromString(bytes);
      outbox_.push_back(m.SerializeAsString());
      next_ = seq + 1;
      highest_sent_ = std::max(highest_sent_, seq);
      ++stats_.sent;
    }
    Write();
  }

  void MaybeEnd() {
    if (!finishing_ || end_sent_ || !welcomed_ || acked_ < last_seq_) return;
    end_sent_ = true;
    v1::AgentMessage m;
    m.mutable_end_session()->set_last_seq(last_seq_);
    outbox_.push_back(m.SerializeAsString());
    Write();
  }

  void Write() {
    if (writing_ || outbox_.empty() || !connected_) return;
    writing_ = true;
    ws_->async_write(asio::buffer(outbox_.front()), [this](beast::error_code ec, size_t) {
      writing_ = false;
      if (ec) return Retry();
      outbox_.pop_front();
      if (!outbox_.empty()) return Write();
      Pump();
    });
  }

  // --- failure ------------------------------------------------------------
  void Retry() {
    if (stopped_ || finished_ || !BeginRetry()) return;
    connected_ = welcomed_ = writing_ = false;
    outbox_.clear();
    ++stats_.reconnects;
    // Exponential backoff with full jitter: uniform in [0, min(max, 0.1 * 2^n)].
    const double cap = std::min(options_.max_backoff_s, 0.1 * std::pow(2.0, std::min(attempts_++, 10)));
    const double wait = std::uniform_real_distribution<double>(0.0, cap)(rng_);
    timer_.expires_after(std::chrono::microseconds(static_cast<int64_t>(wait * 1e6)));
    timer_.async_wait([this](beast::error_code ec) {
      retry_pending_ = false;
      if (!ec) Connect();
    });
  }
  // One retry at a time: a failed read and a failed write of the same
  // connection both land here.
  bool BeginRetry() {
    if (retry_pending_) return false;
    retry_pending_ = true;
    if (ws_) {
      beast::error_code ec;
      beast::get_lowest_layer(*ws_).socket().close(ec);
    }
    return true;
  }

  void Fatal(const std::string& message) {
    if (finished_) return;
    finished_ = true;
    connected_ = false;
    if (ws_) {
      beast::error_code ec;
      beast::get_lowest_layer(*ws_).socket().close(ec);
    }
    done_.set_value(message);
  }

  const UplinkOptions options_;
  std::unique_ptr<Spool> spool_;
  v1::Hello hello_;
  uint64_t session_id_;
  uint64_t resume_skip_up_to_;
  asio::io_context io_;
  std::unique_ptr<websocket::stream<beast::tcp_stream>> ws_;
  beast::flat_buffer in_;
  std::deque<std::string> outbox_;
  asio::steady_timer timer_;
  std::mt19937_64 rng_;
  std::thread thread_;
  std::promise<std::string> done_;
  UplinkStats stats_;
  uint64_t acked_ = 0, next_ = 1, highest_sent_ = 0, last_seq_ = 0;
  int attempts_ = 0;
  bool connected_ = false, welcomed_ = false, writing_ = false, finishing_ = false, end_sent_ = false;
  bool finished_ = false, stopped_ = false, retry_pending_ = false;
};

Status UplinkSink::Write(const sensor::Frame& frame) {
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
  auto impl = std::make_unique<Impl>(options, std::move(spool).value(), session_hello, session_id, spooled);
  impl->StartThread();
  return std::unique_ptr<Uplink>(new Uplink(std::move(impl)));
}

void Uplink::Send(v1::Frame frame) { impl_->Send(std::move(frame)); }
Result<UplinkStats> Uplink::Finish(uint64_t last_seq) { return impl_->Finish(last_seq); }

}  // namespace sonomap::uplink
