// Ingest load (the Ingest issue): N synthetic robots, each its own WebSocket
// connection, send frames of realistic size (a 360-azimuth scan and 2 x 1080
// laser ranges, in the compact form agents send) at 10 Hz (--rate: more) to a real sonomap-server process over loopback for
// a fixed time. Reported per N: durable frames/s (acknowledged), ack latency
// (send -> the Ack covering it) p50/p99/max, bytes per frame serialized
// (frame_B), on the wire (wire_B: what the sockets carried, compressed as an
// agent's link is, WebSocket framing included), stored (frames_B: the pages
// of the frames table and its index over its rows, SQLite's dbstat) and in
// the database's files (db_B: every table, and the WAL, over the frames: a
// short run's WAL and a site's cells weigh in it), the server's peak memory. The loop is bounded in time and
// stops by itself.
//
//   build/bin/sonomap-bench-ingest [SECONDS_PER_RUN (default 8)] [N ...]
//
// With --server HOST:PORT it drives a server that is already running (the
// container load test: tests/containers/load_test.py) instead of starting
// one, with --token (an admin's: it streams as every robot), and --viewers N
// browsers' worth of /ws/viewer subscriptions to the robots' site, whose lag
// (a delta's arrival minus the server's receipt of its newest frame; one
// machine's clock) is reported; they watch on past the end until the feed
// has caught up, and what the server told them (a status) is printed.
// The robots compress their links as agents do (permessage-deflate); on
// one machine their deflating takes cores from the server under test, so
// --plain measures the server without it (the wire column then shows the
// uncompressed bytes).
//
// The database over time: --session S ends each robot's session every S
// seconds (the next on a new connection), --retention S starts the server
// with --frames-retention Ss, and along the run the database's frames, its
// other pages in use, its WAL and the archive are printed (MB/robot-h: the
// database over the robot-hours streamed into it).

#include "common/beast/web_socket.h"
#include "common/host_port.h"
#include "tests/builders.h"
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <boost/asio/connect.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include <boost/beast/http.hpp>

#include "common/cli.h"
#include "common/sqlite/sqlite.h"
#include "proto/sonomap/v1/agent.pb.h"
#include "proto/sonomap/v1/viewer.pb.h"
#include "wire/sensor_conversions.h"

namespace sonomap::bench {
int64_t SocketBytesAcked(int fd);  // socket_bytes.cpp
}  // namespace sonomap::bench

namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace fs = std::filesystem;
namespace v1 = sonomap::v1;
using tcp = asio::ip::tcp;
using Clock = std::chrono::steady_clock;

struct Shared {
  Clock::time_point first_send = Clock::time_point::max(), last_ack{};
  std::vector<double> latencies_ms, viewer_lag_ms;
  uint64_t acked = 0, sent = 0, errors = 0, viewer_deltas = 0, viewer_errors = 0;
  std::map<std::string, int> viewer_statuses;  // what the server told the viewers, and how often
  std::map<std::string, int> failures;         // why robots' and viewers' connections failed, and how often
  double last_send_unix_ms = 0;    // when the last frame was sent (system clock)
  double viewer_newest_ms = 0;     // the newest frame any delta carried, as the server received it
  size_t frame_bytes = 0;     // one frame's AgentMessage, serialized
  uint64_t socket_bytes = 0;  // what the robots' sockets carried to the server (TCP's bytes_acked), all robots
  uint64_t frames_counted = 0;
  uint64_t sessions_closed = 0;
};

// Where the robots and viewers connect, and as whom.
struct Target {
  tcp::endpoint endpoint;
  std::string host;   // the Host header
  std::string token;  // empty: a server without --auth
  bool compressed = true;  // robots offer permessage-deflate, as agents do
  // How often each robot sends a frame (an agent's 10 Hz; --rate offers
  // more frames than 200 robots at 10 Hz, for the server's capacity).
  std::chrono::nanoseconds frame_period{100'000'000};
  double session_s = 0;  // a robot's sessions last this long (0: the whole run)
};

// The paper's robot: 16 mics at 48 kHz, 360 azimuths, two 1080-ray lasers.
const v1::Hello& BaseHello() {
  static const v1::Hello base = [] {
    sonomap::testing::RobotShape shape;
    shape.microphones = 16;
    shape.sample_rate_hz = 48000;
    shape.azimuths = 360;
    shape.lasers = {"front", "back"};
    shape.rays = 1080;
    return sonomap::testing::TestHello(shape);
  }();
  return base;
}

std::string HelloBytes(int robot, const std::string& token) {
  v1::AgentMessage m;
  auto& h = *m.mutable_hello();
  h.set_token(token);
  h.set_robot_id("load-" + std::to_string(robot));
  h.set_site("load");
  const v1::Hello& base = BaseHello();
  *h.mutable_array() = base.array();
  *h.mutable_processing() = base.processing();
  *h.mutable_lasers() = base.lasers();
  auto& map = *h.mutable_prior_map();
  map.set_resolution(0.05);
  map.set_width(180);
  map.set_height(180);
  map.set_cells(std::string(180 * 180, '\0'));
  return m.SerializeAsString();
}

// The pages of the frames table and its indexes over its rows, in the
// stopped server's database (SQLite's dbstat); 0 when it cannot be read.
double StoredFrameBytes(const std::string& db_path) {
  auto db = sonomap::sqlite::Connection::Open(db_path);
  if (!db.ok()) return 0;
  auto st = (*db)->Prepare(
      "SELECT (SELECT SUM(pgsize) FROM dbstat WHERE name IN (SELECT name FROM sqlite_schema WHERE tbl_name = 'frames')),"
      " (SELECT COUNT(*) FROM frames)");
  if (!st.ok()) return 0;
  auto row = st->Step();
  if (!row.ok() || !*row || st->Int(1) == 0) return 0;
  return st->Double(0) / static_cast<double>(st->Int(1));
}

// What a running server's database holds: its frames (rows, and the pages
// of the table and its index) and every other page in use, bytes.
struct DatabaseUse {
  int64_t frames = 0;
  double frames_bytes = 0, other_bytes = 0;
};
DatabaseUse ReadDatabaseUse(const std::string& db_path) {
  DatabaseUse use;
  auto db = sonomap::sqlite::Connection::Open(db_path);
  if (!db.ok()) return use;
  auto st = (*db)->Prepare(
      "SELECT (SELECT COUNT(*) FROM frames),"
      " (SELECT COALESCE(SUM(pgsize), 0) FROM dbstat WHERE name IN (SELECT name FROM sqlite_schema WHERE tbl_name = 'frames')),"
      " (SELECT COALESCE(SUM(pgsize), 0) FROM dbstat)");
  if (!st.ok()) return use;
  if (auto row = st->Step(); !row.ok() || !*row) return use;
  use.frames = st->Int(0);
  use.frames_bytes = st->Double(1);
  use.other_bytes = st->Double(2) - st->Double(1);
  return use;
}

std::string FrameBytes(uint64_t seq, int64_t t_ns, std::mt19937& rng) {
  std::uniform_real_distribution<float> u(0.5f, 8.0f);
  v1::AgentMessage m;
  auto& f = *m.mutable_frame();
  f.set_seq(seq);
  f.set_time_unix_ns(t_ns);
  f.mutable_pose()->mutable_pose()->set_x(1.0 + 0.01 * static_cast<double>(seq));
  for (int i = 0; i < 9; ++i) f.mutable_pose()->add_covariance(i % 4 == 0 ? 1e-4 : 0.0);
  for (auto method : {v1::DOA_METHOD_SRP, v1::DOA_METHOD_MUSIC}) {  // the default: srp,music
    auto& a = *f.add_audio_scans();
    a.set_method(method);
    // The SRP scan calibrated, as the agent sends it, so that the intensity
    // engine maps every frame (its share of the cost is measured below).
    if (method == v1::DOA_METHOD_SRP) a.set_unit(v1::SCAN_POWER_UNIT_MEAN_SQUARE_PA2);
    a.set_band_min_hz(1000);  // the bins of the Hello's band at 48 kHz: 1000 and 5000 Hz exactly
    a.set_band_max_hz(5000);
    if (method != v1::DOA_METHOD_SRP) a.set_unit(v1::SCAN_POWER_UNIT_DIMENSIONLESS);
    // Two sources' lobes over a floor with a little noise: a scan as the
    // agent's look, with the few peaks they have. (The floor's noise is
    // white from one azimuth to the next, which no array's scan is: its
    // scans compress worse than an agent's; wire_bytes.sh measures those.
    // A floor smooth in azimuth instead left the intensity engine no cell
    // to show in 60 s, and the load test's viewers no delta.)
    const double first = 0.01 * static_cast<double>(seq), second = first + 2.0;
    for (int i = 0; i < 360; ++i) {
      const double az = 2 * M_PI * i / 360;
      double p = 1.0 + 0.05 * u(rng);
      for (const double lobe : {first, second}) {
        const double d = std::remainder(az - lobe, 2 * M_PI);
        p += 2.0 * std::exp(-0.5 * d * d / 0.1);
      }
      a.add_powers(static_cast<float>(1e-5 * p));
    }
    for (int p = 0; p < 3; ++p) {
      auto& peak = *a.add_peaks();
      peak.set_azimuth(p);
      peak.set_power(1e-3);
      peak.set_width(0.2);
    }
  }
  // The lasers see the walls of a 20 m x 10 m hall ([-5, 15] x [-5, 5]), with
  // 1 cm of noise: the robot drives along y = 0.
  std::normal_distribution<double> noise(0.0, 0.01);
  sonomap::sensor::LaserMounting resolution;  // rounds as an agent's 1 cm laser does (sensor/laser.h)
  resolution.range_noise_std = 0.01;
  const double x = 1.0 + 0.01 * static_cast<double>(seq);
  for (const auto& mounting : BaseHello().lasers()) {  // front and back, as the Hello declares them
    auto& l = *f.add_lasers();
    l.set_name(mounting.name());
    *l.mutable_mounting() = mounting.pose();
    l.set_angle_min(mounting.angle_min());
    l.set_angle_increment(mounting.angle_increment());
    l.set_range_max(mounting.range_max());
    l.set_time_unix_ns(t_ns);
    const double yaw = mounting.pose().theta(), offset = mounting.pose().x();
    std::vector<float> ranges;
    for (uint32_t i = 0; i < mounting.rays(); ++i) {
      const double a = yaw + mounting.angle_min() + mounting.angle_increment() * i, dx = std::cos(a), dy = std::sin(a),
                   ox = x + offset;
      double r = 1e9;
      if (dx > 1e-9) r = std::min(r, (15 - ox) / dx);
      if (dx < -1e-9) r = std::min(r, (-5 - ox) / dx);
      if (dy > 1e-9) r = std::min(r, 5 / dy);
      if (dy < -1e-9) r = std::min(r, -5 / dy);
      ranges.push_back(static_cast<float>(r + noise(rng)));
    }
    resolution.max_range = mounting.range_max();
    resolution.RoundRanges(ranges);
    l.mutable_ranges()->Assign(ranges.begin(), ranges.end());
  }
  // As an agent sends it: its scans and sweeps compact (sensors.proto).
  v1::Frame compact = sonomap::sensor::ToProto(sonomap::sensor::FromProto(f));
  f = std::move(compact);
  return m.SerializeAsString();
}

// One synthetic robot: Hello, then a frame every 100 ms until `end`.
class Robot : public std::enable_shared_from_this<Robot> {
 public:
  // With target.session_s, the robot ends its session after that long and
  // begins the next one on a new connection (a new Robot), until `end`.
  Robot(asio::io_context& io, int id, const Target& target, Clock::time_point end, Shared& shared, uint32_t round = 0)
      : io_(io), ws_(asio::make_strand(io)), timer_(ws_.get_executor()), id_(id), target_(target), end_(end), shared_(shared),
        rng_(static_cast<uint32_t>(id) + round * 1000003u),
        session_end_(target.session_s > 0 ? std::min(end, Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                                                 std::chrono::duration<double>(target.session_s)))
                                          : Clock::time_point::max()),
        round_(round) {}

  void Start() {
    beast::get_lowest_layer(ws_).async_connect(target_.endpoint, [self = shared_from_this()](beast::error_code ec) {
      if (ec) return self->Error("robot: connect", ec);
      beast::error_code nodelay_ec;
      beast::get_lowest_layer(self->ws_).socket().set_option(tcp::no_delay(true), nodelay_ec);
      self->ws_.binary(true);
      // Compressed as an agent's link is (common/beast/web_socket.h): the
      // server inflates every frame, and that is part of what is measured.
      if (self->target_.compressed) self->ws_.set_option(sonomap::net::AgentLinkCompression());
      self->ws_.async_handshake(self->target_.host, "/ws/agent", [self](beast::error_code ec2) {
        if (ec2) return self->Error("robot: WebSocket handshake", ec2);
        self->hello_ = HelloBytes(self->id_, self->target_.token);
        self->ws_.async_write(asio::buffer(self->hello_), [self](beast::error_code ec3, size_t) {
          if (ec3) return self->Error("robot: Hello", ec3);
          self->Read();
        });
      });
    });
  }

 private:
  void Read() {
    ws_.async_read(buffer_, [self = shared_from_this()](beast::error_code ec, size_t) {
      if (ec) return;
      v1::ServerMessage m;
      m.ParseFromArray(self->buffer_.data().data(), static_cast<int>(self->buffer_.size()));
      self->buffer_.consume(self->buffer_.size());
      const auto now = Clock::now();
      if (m.has_welcome()) {
        self->next_ = Clock::now();
        self->Tick();
      } else if (m.has_ack()) {
        for (auto it = self->in_flight_.begin(); it != self->in_flight_.end() && it->first <= m.ack().up_to_seq();) {
          self->shared_.latencies_ms.push_back(std::chrono::duration<double, std::milli>(now - it->second).count());
          ++self->shared_.acked;
          self->shared_.last_ack = now;
          it = self->in_flight_.erase(it);
        }
        self->CountSocketBytes();
      } else if (m.has_session_closed()) {
        // Every frame is acknowledged; the next session, on a new connection.
        self->CountSocketBytes(true);
        ++self->shared_.sessions_closed;
        if (Clock::now() < self->end_)
          std::make_shared<Robot>(self->io_, self->id_, self->target_, self->end_, self->shared_, self->round_ + 1)->Start();
        self->ws_.async_close(websocket::close_code::normal, [self](beast::error_code) {});
        return;
      } else if (m.has_error()) {
        ++self->shared_.failures["robot: the server's Error: " + m.error().message()];
        return self->Error();
      }
      self->Read();
    });
  }

  // Done and all acknowledged: what went over the socket, deflate and
  // WebSocket framing included (TCP/IP headers not).
  void CountSocketBytes(bool session_closed = false) {
    if ((!session_closed && Clock::now() < end_) || !in_flight_.empty() || !frames_.empty() || counted_) return;
    counted_ = true;
    const int64_t bytes = sonomap::bench::SocketBytesAcked(beast::get_lowest_layer(ws_).socket().native_handle());
    if (bytes < 0) return;
    shared_.socket_bytes += static_cast<uint64_t>(bytes);
    shared_.frames_counted += seq_;
  }

  void Tick() {
    if (Clock::now() >= end_) return CountSocketBytes();  // done sending; acks still read
    if (Clock::now() >= session_end_) {
      // The session's end, behind its frames; the SessionClosed answers it.
      v1::AgentMessage end;
      end.mutable_end_session()->set_last_seq(seq_);
      frames_.push_back(end.SerializeAsString());
      if (frames_.size() == 1) WriteFront();
      return;
    }
    const uint64_t seq = ++seq_;
    frames_.push_back(FrameBytes(seq, 1'700'000'000'000'000'000 + static_cast<int64_t>(seq) * target_.frame_period.count(), rng_));
    if (shared_.frame_bytes == 0) shared_.frame_bytes = frames_.back().size();
    in_flight_[seq] = Clock::now();
    shared_.first_send = std::min(shared_.first_send, in_flight_[seq]);
    ++shared_.sent;
    shared_.last_send_unix_ms =
        std::chrono::duration<double, std::milli>(std::chrono::system_clock::now().time_since_epoch()).count();
    if (frames_.size() == 1) WriteFront();
    next_ += std::chrono::duration_cast<Clock::duration>(target_.frame_period);
    timer_.expires_at(next_);
    timer_.async_wait([self = shared_from_this()](beast::error_code ec) {
      if (!ec) self->Tick();
    });
  }

  void WriteFront() {
    ws_.async_write(asio::buffer(frames_.front()), [self = shared_from_this()](beast::error_code ec, size_t) {
      if (ec) return self->Error("robot: a frame's write", ec);
      self->frames_.pop_front();
      if (!self->frames_.empty()) self->WriteFront();
    });
  }

  void Error() { ++shared_.errors; }
  void Error(const std::string& step, beast::error_code ec) {
    ++shared_.failures[step + ": " + ec.message()];
    Error();
  }

  asio::io_context& io_;
  websocket::stream<beast::tcp_stream> ws_;
  asio::steady_timer timer_;
  int id_;
  const Target& target_;
  Clock::time_point end_, next_;
  Shared& shared_;
  std::mt19937 rng_;
  beast::flat_buffer buffer_;
  std::string hello_;
  std::deque<std::string> frames_;
  std::map<uint64_t, Clock::time_point> in_flight_;
  uint64_t seq_ = 0;
  bool counted_ = false;
  Clock::time_point session_end_;
  uint32_t round_;
};

// One browser's worth of /ws/viewer: subscribes to the robots' site and
// measures each layer delta's lag.
class Viewer : public std::enable_shared_from_this<Viewer> {
 public:
  Viewer(asio::io_context& io, const Target& target, Shared& shared) : ws_(asio::make_strand(io)), target_(target), shared_(shared) {}

  void Start() {
    beast::get_lowest_layer(ws_).async_connect(target_.endpoint, [self = shared_from_this()](beast::error_code ec) {
      if (ec) return self->Error("viewer: connect", ec);
      if (!self->target_.token.empty())
        self->ws_.set_option(websocket::stream_base::decorator([token = self->target_.token](websocket::request_type& req) {
          req.set(beast::http::field::authorization, "Bearer " + token);
        }));
      self->ws_.binary(true);
      self->ws_.async_handshake(self->target_.host, "/ws/viewer", [self](beast::error_code ec2) {
        if (ec2) return self->Error("viewer: WebSocket handshake", ec2);
        v1::ViewerRequest request;
        request.mutable_subscribe()->set_site("load");
        request.mutable_subscribe()->set_engine("intensity");
        self->request_ = request.SerializeAsString();
        self->ws_.async_write(asio::buffer(self->request_), [self](beast::error_code ec3, size_t) {
          if (ec3) return self->Error("viewer: subscribe", ec3);
          self->Read();
        });
      });
    });
  }
  void Stop() {
    asio::post(ws_.get_executor(), [self = shared_from_this()] {
      beast::error_code ec;
      beast::get_lowest_layer(self->ws_).socket().close(ec);
    });
  }

 private:
  void Read() {
    ws_.async_read(buffer_, [self = shared_from_this()](beast::error_code ec, size_t) {
      if (ec) return;
      v1::ViewerMessage m;
      m.ParseFromArray(self->buffer_.data().data(), static_cast<int>(self->buffer_.size()));
      self->buffer_.consume(self->buffer_.size());
      if (m.has_layer_delta() && m.layer_delta().newest_received_unix_ms() > 0) {
        const double now_ms =
            std::chrono::duration<double, std::milli>(std::chrono::system_clock::now().time_since_epoch()).count();
        self->shared_.viewer_lag_ms.push_back(now_ms - m.layer_delta().newest_received_unix_ms());
        self->shared_.viewer_newest_ms = std::max(self->shared_.viewer_newest_ms, m.layer_delta().newest_received_unix_ms());
        ++self->shared_.viewer_deltas;
      }
      if (m.has_status() && m.status().level() == v1::ServerStatus::CLOSING) ++self->shared_.viewer_errors;
      if (m.has_status()) ++self->shared_.viewer_statuses[m.status().message()];
      self->Read();
    });
  }
  void Error(const std::string& step, beast::error_code ec) {
    ++shared_.failures[step + ": " + ec.message()];
    ++shared_.viewer_errors;
  }

  websocket::stream<beast::tcp_stream> ws_;
  const Target& target_;
  Shared& shared_;
  beast::flat_buffer buffer_;
  std::string request_;
};

double Percentile(std::vector<double>& v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
}

// The database's files in `dir` (the database, its WAL and lock), and the
// archive's (DB.archive, the retention's).
uintmax_t DatabaseBytes(const fs::path& dir) {
  uintmax_t bytes = 0;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.is_regular_file(ec)) bytes += e.file_size(ec);
  return bytes;
}
uintmax_t ArchiveBytes(const fs::path& dir) {
  uintmax_t bytes = 0;
  std::error_code ec;
  for (const auto& e : fs::recursive_directory_iterator(dir / "load.db.archive", ec))
    if (e.is_regular_file(ec)) bytes += e.file_size(ec);
  return bytes;
}

struct ServerProcess {
  pid_t pid = -1;
  uint16_t port = 0;
  // retention_s > 0: the server keeps closed sessions' frames that long
  // (--frames-retention), checking every second.
  ServerProcess(const std::string& db, int retention_s = 0) {
    const std::string retention = retention_s > 0 ? std::to_string(retention_s) + "s" : "0";
    int fds[2];
    if (pipe(fds) != 0) std::abort();
    pid = fork();
    if (pid == 0) {
      dup2(fds[1], 1);
      close(fds[0]);
      // Every synthetic robot comes from 127.0.0.1: lift the per-address cap.
      execl(SONOMAP_SERVER, SONOMAP_SERVER, "--db", db.c_str(), "--listen", "127.0.0.1:0", "--max-connections-per-address",
            "100000", "--frames-retention", retention.c_str(), "--retention-check", "1", "--log-level", "warn",
            static_cast<char*>(nullptr));
      _exit(127);
    }
    close(fds[1]);
    std::string text;
    char buf[256];
    ssize_t n;
    while (text.find('\n') == std::string::npos && (n = read(fds[0], buf, sizeof buf)) > 0) text.append(buf, static_cast<size_t>(n));
    close(fds[0]);
    const auto at = text.find("127.0.0.1:");
    if (at == std::string::npos) {
      std::fprintf(stderr, "server did not start: %s\n", text.c_str());
      std::exit(1);
    }
    port = static_cast<uint16_t>(std::stoi(text.substr(at + 10)));
  }
  // The server's CPU time so far (user + system), seconds.
  double CpuSeconds() const {
    std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
    std::string text((std::istreambuf_iterator<char>(stat)), std::istreambuf_iterator<char>());
    std::istringstream fields(text.substr(text.rfind(')') + 2));  // after "pid (comm) "
    std::string field;
    double ticks = 0;
    for (int i = 3; i <= 15 && fields >> field; ++i)
      if (i == 14 || i == 15) ticks += std::stod(field);  // utime, stime
    return ticks / static_cast<double>(sysconf(_SC_CLK_TCK));
  }
  // One value of the server's /metrics.
  double Metric(const std::string& name) const {
    asio::io_context io;
    beast::tcp_stream stream(io);
    stream.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
    beast::http::request<beast::http::empty_body> req{beast::http::verb::get, "/metrics", 11};
    req.set(beast::http::field::host, "127.0.0.1");
    beast::http::write(stream, req);
    beast::flat_buffer buffer;
    beast::http::response<beast::http::string_body> res;
    beast::http::read(stream, buffer, res);
    const std::string& body = res.body();
    const auto at = body.find("\n" + name + " ");
    return at == std::string::npos ? -1.0 : std::stod(body.substr(at + name.size() + 2));
  }
  // Peak resident memory, kB (VmHWM).
  long PeakKb() const {
    std::ifstream status("/proc/" + std::to_string(pid) + "/status");
    std::string line;
    while (std::getline(status, line))
      if (line.rfind("VmHWM:", 0) == 0) return std::stol(line.substr(6));
    return -1;
  }
  ~ServerProcess() {
    kill(pid, SIGTERM);
    waitpid(pid, nullptr, 0);
  }
};

const std::vector<sonomap::CliOption> kOptions = {
    {"server", "HOST:PORT", "drive this running server instead of starting one", ""},
    {"token", "T", "with --server: the token (an admin's, to stream as every robot)", "none"},
    {"viewers", "N", "with --server: /ws/viewer subscriptions to the robots' site, whose lag is reported", "0"},
    {"plain", "", "robots do not compress their links: the server's capacity without the clients' deflate on the same cores", ""},
    {"rate", "HZ", "frames each robot sends a second (1 to 100): above an agent's 10 Hz, the server's capacity past what 200 robots offer", "10"},
    {"session", "S", "each robot ends its session after S seconds and begins the next on a new connection", "the whole run"},
    {"retention", "S", "the server keeps closed sessions' frames S seconds (--frames-retention), then archives them; the database's and "
                       "the archive's sizes are printed along the run", "forever"},
    {"help", "", "print this help and exit", ""},
};

void PrintHelp() {
  std::printf("usage: sonomap-bench-ingest [options] [SECONDS] [ROBOTS ...]\n\n"
              "Starts a real sonomap-server on loopback and drives ROBOTS synthetic agents at 10 Hz (--rate) for SECONDS\n"
              "each (default: 8 s; 1 10 50 200 400 robots); prints durable frames/s, ack latency and memory.\n\n"
              "options:\n%s",
              sonomap::FormatOptions(kOptions).c_str());
}

}  // namespace

int main(int argc, char** argv) {
  if (argc > 1 && std::string(argv[1]) == "-h") {
    PrintHelp();
    return 0;
  }
  auto args = sonomap::CliArgs::Parse(argc, argv, 1, kOptions);
  if (!args.ok()) {
    std::fprintf(stderr, "sonomap-bench-ingest: %s\n", args.message().c_str());
    return 2;
  }
  if (args->Has("help")) {
    PrintHelp();
    return 0;
  }
  const std::string server_address = args->GetOr("server", "");
  const std::string token = args->GetOr("token", "");
  auto viewer_count = args->GetInt("viewers", 0, 0, 10000);
  if (!viewer_count.ok()) {
    std::fprintf(stderr, "sonomap-bench-ingest: %s\n", viewer_count.message().c_str());
    return 2;
  }
  const int viewers = static_cast<int>(*viewer_count);
  auto rate = args->GetInt("rate", 10, 1, 100);
  if (!rate.ok()) {
    std::fprintf(stderr, "sonomap-bench-ingest: %s\n", rate.message().c_str());
    return 2;
  }
  auto session_s = args->GetInt("session", 0, 1, 86400);
  auto retention_s = args->GetInt("retention", 0, 1, 86400);
  for (const auto* r : {&session_s, &retention_s})
    if (!r->ok()) {
      std::fprintf(stderr, "sonomap-bench-ingest: %s\n", r->message().c_str());
      return 2;
    }
  if (*retention_s > 0 && !server_address.empty()) {
    std::fprintf(stderr, "sonomap-bench-ingest: --retention starts its own server: not with --server\n");
    return 2;
  }
  const std::vector<std::string>& positional = args->positional();
  if (viewers > 0 && server_address.empty()) {
    std::fprintf(stderr, "sonomap-bench-ingest: --viewers needs --server\n");
    return 2;
  }
  for (size_t i = 0; i < positional.size(); ++i) {
    char* end = nullptr;
    const double v = std::strtod(positional[i].c_str(), &end);
    if (end == positional[i].c_str() || *end != '\0' || !(v > 0) || (i > 0 && v != static_cast<int>(v))) {
      std::fprintf(stderr, "sonomap-bench-ingest: expected [SECONDS] [ROBOTS ...] as positive numbers, got \"%s\" (see --help)\n",
                   positional[i].c_str());
      return 2;
    }
  }
  const double seconds = !positional.empty() ? std::atof(positional[0].c_str()) : 8.0;
  std::vector<int> counts;
  for (size_t i = 1; i < positional.size(); ++i) counts.push_back(std::atoi(positional[i].c_str()));
  if (counts.empty()) counts = {1, 10, 50, 200, 400};  // 400: headroom past the target
  Target target;
  target.token = token;
  target.compressed = !args->Has("plain");
  target.frame_period = std::chrono::nanoseconds(1'000'000'000 / *rate);
  target.session_s = static_cast<double>(*session_s);
  if (!server_address.empty()) {
    const auto host_port = sonomap::ParseHostPort(server_address);
    asio::io_context resolve_io;
    tcp::resolver resolver(resolve_io);
    beast::error_code ec;
    const auto found = !host_port.ok() ? tcp::resolver::results_type()
                                       : resolver.resolve(host_port->host, std::to_string(host_port->port), ec);
    if (!host_port.ok() || ec || found.empty()) {
      std::fprintf(stderr, "sonomap-bench-ingest: --server: cannot resolve \"%s\" as HOST:PORT%s%s\n", server_address.c_str(),
                   ec ? ": " : "", ec ? ec.message().c_str() : "");
      return 2;
    }
    target.endpoint = found.begin()->endpoint();
    target.host = server_address;
  }
  const bool external = !server_address.empty();
  std::printf("%6s %10s %10s %12s %9s %9s %9s %8s %10s %11s %10s %12s %9s %7s", "robots", "sent", "lost", "durable/s", "p50_ms", "p99_ms",
              "max_ms", "frame_B", "wire_B/fr", "frames_B/fr", "db_B/fr", "server_MB", "engine_%", "errors");
  std::printf(" %11s", "MB/robot-h");
  if (viewers > 0) std::printf(" %8s %9s %12s %12s %9s", "viewers", "deltas", "lag_p50_ms", "lag_p99_ms", "v_errors");
  std::printf("\n");
  for (int n : counts) {
    const fs::path dir = fs::temp_directory_path() / ("sonomap_bench_ingest_" + std::to_string(getpid()) + "_" + std::to_string(n));
    uint64_t acked = 0, sent = 0, errors = 0;
    double p50 = 0, p99 = 0, worst = 0, rate = 0;
    size_t frame = 0;
    double wire = 0;
    long peak_kb = 0;
    double engine_share = 0;
    Shared shared;
    {
      std::unique_ptr<ServerProcess> server;
      if (!external) {
        fs::remove_all(dir);
        fs::create_directories(dir);
        server = std::make_unique<ServerProcess>((dir / "load.db").string(), static_cast<int>(*retention_s));
        target.endpoint = tcp::endpoint(asio::ip::make_address("127.0.0.1"), server->port);
        target.host = "127.0.0.1";
      }
      // With --retention: the database's and the archive's sizes along the run.
      struct SizeSample {
        double t_s;
        DatabaseUse use;
        double wal_mb, archive_mb, archived;
      };
      std::vector<SizeSample> sizes;
      std::atomic<bool> sampling{*retention_s > 0 && server != nullptr};
      std::thread sampler;
      if (sampling)
        sampler = std::thread([&, begin = Clock::now()] {
          const auto every = std::chrono::duration<double>(std::max(1.0, seconds / 12));
          for (auto next = begin; sampling; next += std::chrono::duration_cast<Clock::duration>(every)) {
            while (sampling && Clock::now() < next) std::this_thread::sleep_for(std::chrono::milliseconds(50));
            if (!sampling) break;
            std::error_code ec;
            const auto wal = fs::file_size(dir / "load.db-wal", ec);
            sizes.push_back({std::chrono::duration<double>(Clock::now() - begin).count(), ReadDatabaseUse((dir / "load.db").string()),
                             ec ? 0.0 : static_cast<double>(wal) / 1e6, static_cast<double>(ArchiveBytes(dir)) / 1e6,
                             server->Metric("sonomap_retention_sessions_archived_total")});
          }
        });
      asio::io_context io;
      const auto start = Clock::now();
      const auto end = start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
      for (int r = 0; r < n; ++r) std::make_shared<Robot>(io, r, target, end, shared)->Start();
      // The viewers come once the robots' Hellos have made the site.
      std::vector<std::shared_ptr<Viewer>> watching;
      asio::steady_timer start_viewers(io);
      start_viewers.expires_at(start + std::chrono::seconds(1));
      start_viewers.async_wait([&](beast::error_code) {
        for (int v = 0; v < viewers; ++v) {
          watching.push_back(std::make_shared<Viewer>(io, target, shared));
          watching.back()->Start();
        }
      });
      // Run past the end, then on until every frame sent is acknowledged: a
      // loaded server acknowledges late, which is not a loss. Bounded: 10 s
      // in which nothing more is acknowledged ends the wait, and what is
      // still unacknowledged then counts as lost.
      std::thread runner([&] {
        io.run_until(end + std::chrono::seconds(2));
        auto progress_at = Clock::now();
        uint64_t acked_then = shared.acked;
        while (!io.stopped() && shared.acked < shared.sent && Clock::now() - progress_at < std::chrono::seconds(10)) {
          io.run_for(std::chrono::milliseconds(100));
          if (shared.acked != acked_then) {
            acked_then = shared.acked;
            progress_at = Clock::now();
          }
        }
        if (viewers == 0) return;
        // The viewers watch until the map feed has caught up (a loaded
        // server's feed lags, and that lag is what they measure): a delta
        // carrying a frame received after the last one was sent; or, once
        // deltas have come, 20 s without one (the last frames may change no
        // cell); at most 300 s past the end. The first delta may come late.
        progress_at = Clock::now();
        uint64_t deltas_then = shared.viewer_deltas;
        while (!io.stopped() && shared.viewer_newest_ms < shared.last_send_unix_ms &&
               Clock::now() < end + std::chrono::seconds(300) &&
               !(shared.viewer_deltas > 0 && Clock::now() - progress_at > std::chrono::seconds(20))) {
          io.run_for(std::chrono::milliseconds(100));
          if (shared.viewer_deltas != deltas_then) {
            deltas_then = shared.viewer_deltas;
            progress_at = Clock::now();
          }
        }
        for (auto& v : watching) v->Stop();
        io.run_for(std::chrono::milliseconds(200));
      });
      runner.join();
      sampling = false;
      if (sampler.joinable()) sampler.join();
      if (!sizes.empty()) {
        std::printf("  %d robots, sessions of %d s, retention %d s: the database's frames (rows and MB of their table and index),\n"
                    "  its other pages in use (maps, sessions' records and what each observed), its WAL file, and the archive\n",
                    n, static_cast<int>(*session_s), static_cast<int>(*retention_s));
        std::printf("  %8s %10s %10s %10s %8s %12s %10s\n", "t_s", "frames", "frames_MB", "other_MB", "wal_MB", "archive_MB", "archived");
        for (const auto& z : sizes)
          std::printf("  %8.0f %10lld %10.1f %10.1f %8.1f %12.1f %10.0f\n", z.t_s, static_cast<long long>(z.use.frames),
                      z.use.frames_bytes / 1e6, z.use.other_bytes / 1e6, z.wal_mb, z.archive_mb, z.archived);
      }
      if (server) {
        peak_kb = server->PeakKb();
        // Let the feed finish what it was given, then weigh its engines' CPU
        // against the whole server's: ingest, storage, feed and maps.
        for (int k = 0; k < 100 && server->Metric("sonomap_map_lag_items") > 0; ++k)
          std::this_thread::sleep_for(std::chrono::milliseconds(50));
        engine_share = server->Metric("sonomap_map_engine_cpu_seconds_total") / std::max(server->CpuSeconds(), 1e-9);
      }
      sent = shared.sent;
      acked = shared.acked;
      errors = shared.errors;
      frame = shared.frame_bytes;
      wire = shared.frames_counted ? static_cast<double>(shared.socket_bytes) / static_cast<double>(shared.frames_counted) : 0.0;
      auto& l = shared.latencies_ms;
      p50 = Percentile(l, 0.5);
      p99 = Percentile(l, 0.99);
      worst = l.empty() ? 0 : l.back();
      // Over the span actually used: first frame sent to last ack.
      const double span = std::chrono::duration<double>(shared.last_ack - shared.first_send).count();
      rate = span > 0 ? static_cast<double>(acked) / span : 0.0;
    }
    char db_text[32] = "-", frames_text[32] = "-", mem_text[32] = "-", engine_text[32] = "-", robot_hour_text[32] = "-";
    if (!external) {
      if (const double stored = StoredFrameBytes((dir / "load.db").string()); stored > 0)
        std::snprintf(frames_text, sizeof frames_text, "%.0f", stored);
      const double db_bytes = static_cast<double>(DatabaseBytes(dir));
      std::snprintf(db_text, sizeof db_text, "%.0f", acked ? db_bytes / static_cast<double>(acked) : 0.0);
      // The database's size over the robot-hours streamed into it.
      const double robot_hours = static_cast<double>(acked) / (1e9 / static_cast<double>(target.frame_period.count()) * 3600.0);
      if (robot_hours > 0) std::snprintf(robot_hour_text, sizeof robot_hour_text, "%.1f", db_bytes / robot_hours / 1e6);
      std::snprintf(mem_text, sizeof mem_text, "%.1f", static_cast<double>(peak_kb) / 1024.0);
      std::snprintf(engine_text, sizeof engine_text, "%.1f", 100.0 * engine_share);
      fs::remove_all(dir);
    }
    std::printf("%6d %10llu %10llu %12.0f %9.1f %9.1f %9.1f %8zu %10.0f %11s %10s %12s %9s %7llu", n,
                static_cast<unsigned long long>(sent), static_cast<unsigned long long>(sent - acked), rate, p50, p99, worst, frame, wire,
                frames_text, db_text, mem_text, engine_text,
                static_cast<unsigned long long>(errors));
    std::printf(" %11s", robot_hour_text);
    if (viewers > 0)
      std::printf(" %8d %9llu %12.1f %12.1f %9llu", viewers, static_cast<unsigned long long>(shared.viewer_deltas),
                  Percentile(shared.viewer_lag_ms, 0.5), Percentile(shared.viewer_lag_ms, 0.99),
                  static_cast<unsigned long long>(shared.viewer_errors));
    std::printf("\n");
    for (const auto& [message, times] : shared.viewer_statuses)
      std::printf("  the viewers were told %d time(s): %s\n", times, message.c_str());
    for (const auto& [why, times] : shared.failures) std::printf("  %d time(s): %s\n", times, why.c_str());
    // A server started by hand keeps its default per-address limit; all of
    // these connections come from one address.
    if (external && !shared.failures.empty() && n + viewers > 64)
      std::printf("  (%d connections from one address: a server's --max-connections-per-address is 64 unless set)\n",
                  n + viewers);
    std::fflush(stdout);
  }
  if (!external)
    std::printf("targets (issue 26): >= 5000 durable frames/s on 2 cores (200 robots offer 2000 at 10 Hz: --rate 25 offers\n"
                "5000); ack p99 <= 50 ms at 200 robots at 10 Hz; viewer lag p99 <= 300 ms with 20 viewers (--viewers);\n"
                "frames_B/fr <= 3000; engine_%% (the mapping engines' CPU over the server's, in the same run) < 50\n");
  return 0;
}
