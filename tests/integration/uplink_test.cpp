// Real agents streaming to a real server over loopback: nothing lost, nothing
// stored twice, across the server's and the agent's deaths.

#include <gtest/gtest.h>

#include "tests/test_dir.h"
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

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
  Process Agent(uint16_t port, const std::vector<std::string>& extra) {
    std::vector<std::string> args = {SONOMAP_AGENT, "simulate", "--quiet", "--scenario", "robot_agent/scenarios/room7x4-mixed.json",
                                     "--server", "ws://127.0.0.1:" + std::to_string(port), "--site", "room", "--robot", "r1",
                                     "--spool", Path("spool.db")};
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
    EXPECT_EQ(st->Int(1), st->Int(4) - st->Int(3) + 1) << "a gap in the frames";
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
    std::this_thread::sleep_for(std::chrono::milliseconds(1500));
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

}  // namespace
