// Ingest load (the Ingest issue): N synthetic robots, each its own WebSocket
// connection, send frames of realistic size (a 360-azimuth scan and 2 x 1080
// laser ranges) at 10 Hz to a real sonomap-server process over loopback for
// a fixed time. Reported per N: durable frames/s (acknowledged), ack latency
// (send -> the Ack covering it) p50/p99/max, bytes per frame on the wire and
// in the database, the server's peak memory. The loop is bounded in time and
// stops by itself.
//
//   build/bin/sonomap-bench-ingest [SECONDS_PER_RUN (default 8)] [N ...]

#include "tests/builders.h"
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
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

#include "proto/sonomap/v1/agent.pb.h"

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
  std::vector<double> latencies_ms;
  uint64_t acked = 0, sent = 0, errors = 0;
  size_t wire_bytes = 0;
};

std::string HelloBytes(int robot) {
  v1::AgentMessage m;
  auto& h = *m.mutable_hello();
  h.set_robot_id("load-" + std::to_string(robot));
  h.set_site("load");
  sonomap::testing::RobotShape shape;  // the paper's robot: 16 mics at 48 kHz, 360 azimuths, two 1080-ray lasers
  shape.microphones = 16;
  shape.sample_rate_hz = 48000;
  shape.azimuths = 360;
  shape.lasers = {"front", "back"};
  shape.rays = 1080;
  const v1::Hello base = sonomap::testing::TestHello(shape);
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
    a.set_band_min_hz(1000);
    a.set_band_max_hz(5000);
    // Two sources' lobes over a floor with a little noise: a scan as the
    // agent's look, with the few peaks they have.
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
  const double x = 1.0 + 0.01 * static_cast<double>(seq);
  for (const auto& [name, yaw, offset] : {std::tuple{"front", 0.0, 0.2}, std::tuple{"back", M_PI, -0.2}}) {
    auto& l = *f.add_lasers();
    l.set_name(name);
    l.mutable_mounting()->set_x(offset);
    l.mutable_mounting()->set_theta(yaw);
    l.set_angle_min(-2.35);
    l.set_angle_increment(0.00436);
    for (int i = 0; i < 1080; ++i) {
      const double a = yaw - 2.35 + 0.00436 * i, dx = std::cos(a), dy = std::sin(a), ox = x + offset;
      double r = 1e9;
      if (dx > 1e-9) r = std::min(r, (15 - ox) / dx);
      if (dx < -1e-9) r = std::min(r, (-5 - ox) / dx);
      if (dy > 1e-9) r = std::min(r, 5 / dy);
      if (dy < -1e-9) r = std::min(r, -5 / dy);
      l.add_ranges(static_cast<float>(r + noise(rng)));
    }
  }
  return m.SerializeAsString();
}

// One synthetic robot: Hello, then a frame every 100 ms until `end`.
class Robot : public std::enable_shared_from_this<Robot> {
 public:
  Robot(asio::io_context& io, int id, uint16_t port, Clock::time_point end, Shared& shared)
      : ws_(asio::make_strand(io)), timer_(ws_.get_executor()), id_(id), port_(port), end_(end), shared_(shared), rng_(id) {}

  void Start() {
    beast::get_lowest_layer(ws_).async_connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port_),
                                               [self = shared_from_this()](beast::error_code ec) {
      if (ec) return self->Error();
      beast::error_code nodelay_ec;
      beast::get_lowest_layer(self->ws_).socket().set_option(tcp::no_delay(true), nodelay_ec);
      self->ws_.binary(true);
      self->ws_.async_handshake("127.0.0.1", "/ws/agent", [self](beast::error_code ec2) {
        if (ec2) return self->Error();
        self->hello_ = HelloBytes(self->id_);
        self->ws_.async_write(asio::buffer(self->hello_), [self](beast::error_code ec3, size_t) {
          if (ec3) return self->Error();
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
      } else if (m.has_error()) {
        std::fprintf(stderr, "robot %d: %s\n", self->id_, m.error().message().c_str());
        return self->Error();
      }
      self->Read();
    });
  }

  void Tick() {
    if (Clock::now() >= end_) return;  // done sending; acks still read
    const uint64_t seq = ++seq_;
    frames_.push_back(FrameBytes(seq, 1'700'000'000'000'000'000 + static_cast<int64_t>(seq) * 100'000'000, rng_));
    if (shared_.wire_bytes == 0) shared_.wire_bytes = frames_.back().size();
    in_flight_[seq] = Clock::now();
    shared_.first_send = std::min(shared_.first_send, in_flight_[seq]);
    ++shared_.sent;
    if (frames_.size() == 1) WriteFront();
    next_ += std::chrono::milliseconds(100);
    timer_.expires_at(next_);
    timer_.async_wait([self = shared_from_this()](beast::error_code ec) {
      if (!ec) self->Tick();
    });
  }

  void WriteFront() {
    ws_.async_write(asio::buffer(frames_.front()), [self = shared_from_this()](beast::error_code ec, size_t) {
      if (ec) return self->Error();
      self->frames_.pop_front();
      if (!self->frames_.empty()) self->WriteFront();
    });
  }

  void Error() { ++shared_.errors; }

  websocket::stream<beast::tcp_stream> ws_;
  asio::steady_timer timer_;
  int id_;
  uint16_t port_;
  Clock::time_point end_, next_;
  Shared& shared_;
  std::mt19937 rng_;
  beast::flat_buffer buffer_;
  std::string hello_;
  std::deque<std::string> frames_;
  std::map<uint64_t, Clock::time_point> in_flight_;
  uint64_t seq_ = 0;
};

struct ServerProcess {
  pid_t pid = -1;
  uint16_t port = 0;
  ServerProcess(const std::string& db) {
    int fds[2];
    if (pipe(fds) != 0) std::abort();
    pid = fork();
    if (pid == 0) {
      dup2(fds[1], 1);
      close(fds[0]);
      // Every synthetic robot comes from 127.0.0.1: lift the per-address cap.
      execl(SONOMAP_SERVER, SONOMAP_SERVER, "--db", db.c_str(), "--listen", "127.0.0.1:0", "--max-connections-per-address",
            "100000", static_cast<char*>(nullptr));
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

}  // namespace

int main(int argc, char** argv) {
  if (argc > 1 && (std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h")) {
    std::printf("usage: sonomap-bench-ingest [SECONDS] [ROBOTS ...]\n\n"
                "Starts a real sonomap-server on loopback and drives ROBOTS synthetic agents at 10 Hz for SECONDS\n"
                "each (default: 8 s; 1 10 50 200 400 robots); prints durable frames/s, ack latency and memory.\n");
    return 0;
  }
  for (int i = 1; i < argc; ++i) {
    char* end = nullptr;
    const double v = std::strtod(argv[i], &end);
    if (end == argv[i] || *end != '\0' || !(v > 0) || (i > 1 && v != static_cast<int>(v))) {
      std::fprintf(stderr, "sonomap-bench-ingest: expected [SECONDS] [ROBOTS ...] as positive numbers, got \"%s\" (see --help)\n",
                   argv[i]);
      return 2;
    }
  }
  const double seconds = argc > 1 ? std::atof(argv[1]) : 8.0;
  std::vector<int> counts;
  for (int i = 2; i < argc; ++i) counts.push_back(std::atoi(argv[i]));
  if (counts.empty()) counts = {1, 10, 50, 200, 400};  // 400: headroom past the target
  std::printf("%6s %10s %12s %9s %9s %9s %11s %10s %12s %9s %7s\n", "robots", "sent", "durable/s", "p50_ms", "p99_ms", "max_ms",
              "wire_B/fr", "db_B/fr", "server_MB", "engine_%", "errors");
  for (int n : counts) {
    const fs::path dir = fs::temp_directory_path() / ("sonomap_bench_ingest_" + std::to_string(getpid()) + "_" + std::to_string(n));
    fs::remove_all(dir);
    fs::create_directories(dir);
    const std::string db = (dir / "load.db").string();
    uint64_t acked = 0, sent = 0, errors = 0;
    double p50 = 0, p99 = 0, worst = 0, rate = 0;
    size_t wire = 0;
    long peak_kb = 0;
    double engine_share = 0;
    {
      ServerProcess server(db);
      asio::io_context io;
      Shared shared;
      const auto start = Clock::now();
      const auto end = start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
      for (int r = 0; r < n; ++r) std::make_shared<Robot>(io, r, server.port, end, shared)->Start();
      // Run past the end to collect the last acks, bounded.
      std::thread runner([&] { io.run_for(std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds + 3))); });
      runner.join();
      peak_kb = server.PeakKb();
      // Let the feed finish what it was given, then weigh its engines' CPU
      // against the whole server's: ingest, storage, feed and maps.
      for (int k = 0; k < 100 && server.Metric("sonomap_map_lag_items") > 0; ++k)
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      engine_share = server.Metric("sonomap_map_engine_cpu_seconds_total") / std::max(server.CpuSeconds(), 1e-9);
      sent = shared.sent;
      acked = shared.acked;
      errors = shared.errors;
      wire = shared.wire_bytes;
      auto& l = shared.latencies_ms;
      std::sort(l.begin(), l.end());
      if (!l.empty()) {
        p50 = l[l.size() / 2];
        p99 = l[std::min(l.size() - 1, static_cast<size_t>(0.99 * static_cast<double>(l.size())))];
        worst = l.back();
      }
      // Over the span actually used: first frame sent to last ack.
      const double span = std::chrono::duration<double>(shared.last_ack - shared.first_send).count();
      rate = span > 0 ? static_cast<double>(acked) / span : 0.0;
    }
    uintmax_t db_bytes = 0;
    for (const auto& e : fs::directory_iterator(dir)) db_bytes += e.file_size();
    std::printf("%6d %10llu %12.0f %9.1f %9.1f %9.1f %11zu %10.0f %12.1f %9.1f %7llu\n", n, static_cast<unsigned long long>(sent),
                rate, p50, p99, worst, wire, acked ? static_cast<double>(db_bytes) / static_cast<double>(acked) : 0.0,
                static_cast<double>(peak_kb) / 1024.0, 100.0 * engine_share, static_cast<unsigned long long>(errors));
    std::fflush(stdout);
    fs::remove_all(dir);
  }
  std::printf("targets: >= 2000 durable frames/s at 200 robots; p99 <= 50 ms at 50 robots; engine_%% (the mapping\n"
              "engines' CPU over the server's, in the same run) < 50\n");
  return 0;
}
