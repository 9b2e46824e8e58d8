// Real agents streaming to a real server over loopback: nothing lost, nothing
// stored twice, across the server's and the agent's deaths.

#include <gtest/gtest.h>

#include <algorithm>

#include "tests/test_dir.h"
#include <signal.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>

#include "proto/sonomap/v1/agent.pb.h"
#include "server/storage/repository.h"
#include "tests/integration/process.h"

namespace {

namespace fs = std::filesystem;

using sonomap::testing::Process;

class UplinkTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::sonomap::testing::FreshTestDir("uplink");
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& n) const { return (dir_ / n).string(); }

  Process Server(uint16_t port, std::vector<std::string> extra = {}) {
    std::vector<std::string> args = {SONOMAP_SERVER, "--db", Path("server.db"), "--listen", "127.0.0.1:" + std::to_string(port)};
    args.insert(args.end(), extra.begin(), extra.end());
    Process p = Process::Start(args);
    EXPECT_TRUE(p.WaitFor("listening on http://127.0.0.1:")) << p.text;
    EXPECT_TRUE(p.WaitFor("\n"));
    return p;
  }
  static uint16_t PortOf(const Process& p) {
    return static_cast<uint16_t>(std::stoi(p.text.substr(p.text.find("127.0.0.1:") + 10)));
  }
  // The spool is spool.db unless `extra` names another.
  Process Agent(uint16_t port, const std::vector<std::string>& extra) {
    std::vector<std::string> args = {SONOMAP_AGENT, "simulate", "--quiet", "--scenario", "robot_agent/scenarios/room7x4-mixed.json",
                                     "--server", "ws://127.0.0.1:" + std::to_string(port), "--site", "room", "--robot", "r1"};
    if (std::find(extra.begin(), extra.end(), "--spool") == extra.end()) {
      args.push_back("--spool");
      args.push_back(Path("spool.db"));
    }
    args.insert(args.end(), extra.begin(), extra.end());
    return Process::Start(args);
  }
  // Sessions and distinct frames in the server's database.
  std::pair<int64_t, int64_t> Stored() {
    auto db = sonomap::storage::Database::Open(Path("server.db"));
    EXPECT_TRUE(db.ok()) << db.message();
    auto st = (*db)->Prepare("SELECT (SELECT COUNT(*) FROM sessions), COUNT(*), COUNT(DISTINCT session_id || '/' || seq), "
                             "COALESCE(MIN(seq), 0), COALESCE(MAX(seq), 0) FROM frames");
    EXPECT_TRUE(*st->Step());
    EXPECT_EQ(st->Int(1), st->Int(2)) << "a frame stored twice";
    if (st->Int(1) > 0) {
      EXPECT_EQ(st->Int(1), st->Int(4) - st->Int(3) + 1) << "a gap in the frames";
    }
    return {st->Int(0), st->Int(1)};
  }
  fs::path dir_;
};

TEST_F(UplinkTest, OneSessionEndToEnd) {
  Process server = Server(0);
  Process agent = Agent(PortOf(server), {"--duration", "5"});
  EXPECT_EQ(agent.Wait(), 0) << agent.text;
  EXPECT_NE(agent.text.find("closed with 49 frames; sent 49, acked 49, retransmitted 0"), std::string::npos) << agent.text;
  EXPECT_EQ(Stored(), (std::pair<int64_t, int64_t>{1, 49}));
}

TEST_F(UplinkTest, ServerKilledAndRestartedMidSession) {
  Process first = Server(0);
  const uint16_t port = PortOf(first);
  Process agent = Agent(port, {"--duration", "4", "--realtime"});
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  first.Kill();  // SIGKILL: no flush, no goodbye
  std::this_thread::sleep_for(std::chrono::milliseconds(700));
  Process second = Server(port);
  EXPECT_EQ(agent.Wait(), 0) << agent.text;
  EXPECT_NE(agent.text.find("closed with 39 frames"), std::string::npos) << agent.text;
  EXPECT_EQ(agent.text.find("reconnects 0"), std::string::npos) << agent.text;
  EXPECT_EQ(Stored(), (std::pair<int64_t, int64_t>{1, 39}));
}

TEST_F(UplinkTest, AgentKilledAndRestartedWithItsSpoolResumes) {
  Process server = Server(0);
  const uint16_t port = PortOf(server);
  {
    Process agent = Agent(port, {"--duration", "4", "--realtime"});
    // Killed once the server holds some of its frames (not after a fixed
    // time: under ASan on a loaded machine the start alone can take seconds).
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (Stored().second < 3 && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    agent.Kill();
  }
  const auto [sessions_before, frames_before] = Stored();
  EXPECT_EQ(sessions_before, 1);
  EXPECT_GT(frames_before, 0);
  EXPECT_LT(frames_before, 39);
  Process again = Agent(port, {"--duration", "4"});
  EXPECT_EQ(again.Wait(), 0) << again.text;
  EXPECT_NE(again.text.find("closed with 39 frames"), std::string::npos) << again.text;
  EXPECT_EQ(Stored(), (std::pair<int64_t, int64_t>{1, 39}));  // the same session, every frame once
}

TEST_F(UplinkTest, ARefusedTokenIsOneLineAndExitCodeOne) {
  std::ofstream(Path("auth")) << "agent-token-0123456789 agent r1\n";
  Process server = Server(0, {"--auth", Path("auth")});
  Process agent = Agent(PortOf(server), {"--duration", "1", "--token", "wrong-token-0123456789"});
  EXPECT_EQ(agent.Wait(), 1) << agent.text;
  EXPECT_NE(agent.text.find("sonomap-agent simulate: server refused: token refused\n"), std::string::npos) << agent.text;
  Process ok = Agent(PortOf(server), {"--duration", "1", "--token", "agent-token-0123456789", "--spool", Path("spool2.db")});
  EXPECT_EQ(ok.Wait(), 0) << ok.text;
}

// A server that misbehaves on purpose, in the test process: for its first
// `bad` connections it welcomes the agent, reads a few frames, then answers
// OVERLOADED or INTERNAL in the middle of the agent's writes and hangs up
// (what a server with a full disk does). After that it is a correct
// minimal server: it acks every frame and answers EndSession. A completion
// of a dropped connection that touched the next one's state would crash the
// agent here (and ASan would say where).
class FlakyServer {
 public:
  explicit FlakyServer(int bad) : bad_(bad), acceptor_(io_, {boost::asio::ip::make_address("127.0.0.1"), 0}) {
    thread_ = std::thread([this] { Serve(); });
  }
  ~FlakyServer() {
    stop_ = true;
    boost::system::error_code ec;
    boost::asio::ip::tcp::socket wake(io_);  // unblocks the accept
    wake.connect({boost::asio::ip::make_address("127.0.0.1"), port()}, ec);
    thread_.join();
  }
  uint16_t port() const { return acceptor_.local_endpoint().port(); }
  int connections() const { return connections_; }
  uint64_t frames() const { return frames_; }

 private:
  void Serve() {
    namespace websocket = boost::beast::websocket;
    for (int n = 0; n < 200; ++n) {  // bounded: at most 200 connections
      boost::system::error_code ec;
      boost::asio::ip::tcp::socket socket(io_);
      acceptor_.accept(socket, ec);
      if (ec || stop_) return;
      ++connections_;
      // Blocking reads and writes give up after 10 s: the test cannot hang.
      const timeval limit{10, 0};
      setsockopt(socket.native_handle(), SOL_SOCKET, SO_RCVTIMEO, &limit, sizeof limit);
      setsockopt(socket.native_handle(), SOL_SOCKET, SO_SNDTIMEO, &limit, sizeof limit);
      websocket::stream<boost::asio::ip::tcp::socket> ws(std::move(socket));
      ws.accept(ec);
      if (ec) continue;
      ws.binary(true);
      const bool bad = n < bad_;
      uint64_t acked = 0;
      for (int messages = 0; !ec; ++messages) {
        boost::beast::flat_buffer buffer;
        ws.read(buffer, ec);
        if (ec) break;
        sonomap::v1::AgentMessage in;
        in.ParseFromArray(buffer.data().data(), static_cast<int>(buffer.size()));
        sonomap::v1::ServerMessage out;
        if (in.has_hello()) {
          out.mutable_welcome()->set_session_id(7);
          out.mutable_welcome()->set_last_durable_seq(acked_total_);
          out.mutable_welcome()->set_max_frames_in_flight(64);
        } else if (bad && messages >= 3) {
          out.mutable_error()->set_code(n % 2 ? sonomap::v1::Error::CODE_OVERLOADED : sonomap::v1::Error::CODE_INTERNAL);
          out.mutable_error()->set_message("disk full");
          ws.write(boost::asio::buffer(out.SerializeAsString()), ec);
          // ...and go on reading what the agent still writes, so that its
          // writes keep completing after the error has arrived.
          for (boost::beast::flat_buffer rest; !ec; rest.clear()) ws.read(rest, ec);
          break;
        } else if (in.has_frame()) {
          if (bad) continue;  // nothing durable from a bad connection
          acked = std::max(acked, in.frame().seq());
          acked_total_ = std::max(acked_total_, acked);
          ++frames_;
          out.mutable_ack()->set_up_to_seq(acked);
        } else if (in.has_end_session()) {
          out.mutable_session_closed()->set_session_id(7);
          out.mutable_session_closed()->set_frame_count(in.end_session().last_seq());
          ws.write(boost::asio::buffer(out.SerializeAsString()), ec);
          ws.close(websocket::close_code::normal, ec);
          break;
        }
        ws.write(boost::asio::buffer(out.SerializeAsString()), ec);
      }
    }
  }
  const int bad_;
  boost::asio::io_context io_;
  boost::asio::ip::tcp::acceptor acceptor_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  std::atomic<int> connections_{0};
  std::atomic<uint64_t> frames_{0};
  uint64_t acked_total_ = 0;
};

// Without --spool the spool is in the per-user state folder, and the agent says where.
TEST_F(UplinkTest, TheDefaultSpoolIsInTheUsersStateFolder) {
  Process server = Server(0);
  std::vector<std::string> args = {"/usr/bin/env", "XDG_STATE_HOME=" + Path("state"), SONOMAP_AGENT, "simulate", "--quiet",
                                   "--duration", "1", "--scenario", "robot_agent/scenarios/room7x4-mixed.json", "--server",
                                   "ws://127.0.0.1:" + std::to_string(PortOf(server)), "--site", "room", "--robot", "r5"};
  Process agent = Process::Start(args);
  EXPECT_EQ(agent.Wait(), 0) << agent.text;
  EXPECT_NE(agent.text.find("spool: " + Path("state") + "/sonomap/spool-r5.db\n"), std::string::npos) << agent.text;
  EXPECT_TRUE(fs::exists(Path("state") + "/sonomap/spool-r5.db"));
}

TEST_F(UplinkTest, ErrorsInTheMiddleOfWritesNeverReachTheNextConnection) {
  FlakyServer server(6);
  Process agent = Agent(server.port(), {"--duration", "3"});
  EXPECT_EQ(agent.Wait(), 0) << agent.text;
  EXPECT_GE(server.connections(), 7);
  EXPECT_NE(agent.text.find("server unreachable (the server is in trouble: disk full), retrying in "), std::string::npos)
      << agent.text;
  EXPECT_NE(agent.text.find("frames spooled"), std::string::npos);
  EXPECT_NE(agent.text.find("session 7 closed"), std::string::npos) << agent.text;
}

// No server at all: each attempt says why; --give-up-after ends the run
// with exit 1 and the frames kept, and the next run sends them.
TEST_F(UplinkTest, GivesUpAfterTheGivenTimeAndKeepsTheFrames) {
  // A port that refuses: bound, never listened on.
  boost::asio::io_context io;
  boost::asio::ip::tcp::socket holder(io);
  holder.open(boost::asio::ip::tcp::v4());
  holder.bind({boost::asio::ip::make_address("127.0.0.1"), 0});
  const uint16_t port = holder.local_endpoint().port();
  const auto start = std::chrono::steady_clock::now();
  Process agent = Agent(port, {"--duration", "30", "--give-up-after", "1.5"});
  EXPECT_EQ(agent.Wait(), 1) << agent.text;
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_LT(took, 20.0) << "it should stop soon after 1.5 s without a server";
  EXPECT_NE(agent.text.find("server unreachable (Connection refused), retrying in "), std::string::npos) << agent.text;
  EXPECT_NE(agent.text.find("(--give-up-after 1.5); Connection refused; "), std::string::npos) << agent.text;
  EXPECT_NE(agent.text.find("frames stay in the spool " + Path("spool.db")), std::string::npos) << agent.text;
  holder.close();

  Process server = Server(0);
  Process again = Agent(PortOf(server), {"--duration", "30", "--give-up-after", "30"});
  EXPECT_EQ(again.Wait(), 0) << again.text;
  const auto [sessions, frames] = Stored();
  EXPECT_EQ(sessions, 1);
  EXPECT_GT(frames, 0);
}

}  // namespace
