// sonomap-agent end to end, as a user runs it: real processes, real files.

#include <gtest/gtest.h>

#include "tests/read_frames.h"
#include "tests/run_command.h"
#include "tests/test_dir.h"

#include <array>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include "wire/frame_file.h"

namespace {

namespace fs = std::filesystem;

using Output = sonomap::testing::CommandOutput;
using sonomap::testing::ReadFrames;

Output Agent(const std::string& args) { return sonomap::testing::RunCommand(std::string(SONOMAP_AGENT) + " " + args); }

class AgentTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::sonomap::testing::FreshTestDir("agent");
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

TEST_F(AgentTest, ReplayingARecordingGivesTheSameFramesAsSimulating) {
  const std::string scenario = "robot_agent/scenarios/room7x4-mixed.json";
  ASSERT_EQ(Agent("record --quiet --duration 3 --seed 5 --scenario " + scenario + " --out " + Path("rec")).code, 0);
  ASSERT_EQ(Agent("simulate --quiet --duration 3 --seed 5 --scenario " + scenario + " --out " + Path("sim.frames")).code, 0);
  const Output replay = Agent("replay --quiet --recording " + Path("rec") + " --out " + Path("replay.frames"));
  ASSERT_EQ(replay.code, 0) << replay.text;
  EXPECT_NE(replay.text.find("localisation vs ground truth"), std::string::npos) << replay.text;
  const auto sim = ReadFrames(Path("sim.frames"));
  const auto rep = ReadFrames(Path("replay.frames"));
  ASSERT_EQ(sim.size(), rep.size());
  ASSERT_GE(sim.size(), 30u);  // Hello, 28+ frames, EndSession
  ASSERT_TRUE(sim.front().has_hello());
  ASSERT_TRUE(sim.back().has_end_session());
  const int64_t sim_start = sim.front().hello().started_at_unix_ns();
  const int64_t rep_start = rep.front().hello().started_at_unix_ns();
  for (size_t i = 1; i + 1 < sim.size(); ++i) {
    auto a = sim[i].frame(), b = rep[i].frame();
    // The wall-clock start differs (now vs. when recorded); shift it away.
    const auto shift = [](sonomap::v1::Frame& f, int64_t start) {
      f.set_time_unix_ns(f.time_unix_ns() - start);
      for (auto& a : *f.mutable_audio_scans()) {
        a.set_window_start_unix_ns(a.window_start_unix_ns() - start);
        a.set_window_end_unix_ns(a.window_end_unix_ns() - start);
      }
      for (auto& l : *f.mutable_lasers()) l.set_time_unix_ns(l.time_unix_ns() - start);
    };
    shift(a, sim_start);
    shift(b, rep_start);
    EXPECT_EQ(a.SerializeAsString(), b.SerializeAsString()) << "frame " << a.seq() << " differs";
  }
}

TEST_F(AgentTest, FramesCsvHasOneLinePerFrame) {
  ASSERT_EQ(Agent("simulate --quiet --duration 1 --scenario robot_agent/scenarios/room-1src.json --out " + Path("f")).code, 0);
  const Output csv = Agent("frames --csv --file " + Path("f"));
  ASSERT_EQ(csv.code, 0);
  size_t lines = 0;
  for (char c : csv.text) lines += c == '\n';
  EXPECT_EQ(csv.text.rfind("seq,t,x,y,theta_deg,method,peaks_deg\n", 0), 0u);
  // 1 s: scans at 0.1 s .. 0.9 s (the 10th lacks its last frame's samples),
  // each frame with an SRP and a MUSIC scan (room-1src says srp; music is the other default).
  EXPECT_EQ(lines, 1u + 9u * 2u);
  EXPECT_NE(csv.text.find(",srp,"), std::string::npos);
  EXPECT_NE(csv.text.find(",music,"), std::string::npos);
  const Output summary = Agent("frames " + Path("f"));  // the file as a positional argument
  EXPECT_NE(summary.text.find("9 frames"), std::string::npos) << summary.text;
  EXPECT_NE(summary.text.find("scans srp,music"), std::string::npos) << summary.text;
  ASSERT_EQ(Agent("simulate --quiet --duration 1 --methods music --scenario robot_agent/scenarios/room-1src.json --out " +
                  Path("g")).code, 0);
  EXPECT_NE(Agent("frames " + Path("g")).text.find("scans music of"), std::string::npos);
}

TEST_F(AgentTest, BadInputIsOneClearLine) {
  Output o = Agent("simulate --scenario /nonexistent.json");
  EXPECT_EQ(o.code, 1);
  EXPECT_EQ(o.text, "sonomap-agent simulate: /nonexistent.json: cannot open\n");
  o = Agent("simulate --scenario robot_agent/scenarios/room-1src.json --methods srp,beam");
  EXPECT_EQ(o.code, 1);
  EXPECT_EQ(o.text, "sonomap-agent simulate: --methods: expected a list like srp,music: expected srp, srp_phat or music, "
                    "got \"beam\"\n");
  o = Agent("simulate --scenario robot_agent/scenarios/room-1src.json --methods srp,srp");
  EXPECT_EQ(o.text, "sonomap-agent simulate: --methods: \"srp\" is listed twice in \"srp,srp\"\n");
  o = Agent("simulate --scenario robot_agent/scenarios/room-1src.json --particles 4294967306");
  EXPECT_EQ(o.code, 1);
  EXPECT_EQ(o.text, "sonomap-agent simulate: --particles: expected an integer in [10, 1000000], got \"4294967306\"\n");
  o = Agent("simulate --scenario robot_agent/scenarios/room-1src.json --seed -5");
  EXPECT_EQ(o.text, "sonomap-agent simulate: --seed: expected an integer in [0, 9223372036854775807], got \"-5\"\n");
  o = Agent("simulate --scenario robot_agent/scenarios/room-1src.json --azimuths 100000000");
  EXPECT_EQ(o.text, "sonomap-agent simulate: --azimuths: expected an integer in [4, 36000], got \"100000000\"\n");
  o = Agent("replay --recording /nonexistent");
  EXPECT_EQ(o.text, "sonomap-agent replay: /nonexistent: not a directory\n");
  o = Agent("frobnicate");
  EXPECT_EQ(o.code, 2);
  o = Agent("simulate --duration 1");  // bad usage is 2, a failure 1
  EXPECT_EQ(o.code, 2);
  EXPECT_EQ(o.text, "sonomap-agent simulate: --scenario FILE is required (see --help)\n");
  o = Agent("record --scenario x.json --out y --speed 3");
  EXPECT_EQ(o.code, 2);
  EXPECT_EQ(o.text, "sonomap-agent record: unknown option --speed (see --help)\n");
  std::FILE* f = std::fopen(Path("junk").c_str(), "w");
  std::fputs("not frames", f);
  std::fclose(f);
  o = Agent("frames --file " + Path("junk"));
  EXPECT_EQ(o.code, 1);
  EXPECT_NE(o.text.find("not a frames file"), std::string::npos);
}

TEST_F(AgentTest, HelpAndVersion) {
  for (const char* binary : {SONOMAP_AGENT, SONOMAP_SERVER}) {
    const std::string b(binary);
    std::unique_ptr<FILE, int (*)(FILE*)> pipe(popen((b + " --help").c_str(), "r"), pclose);
    std::array<char, 8192> buf{};
    const size_t n = fread(buf.data(), 1, buf.size() - 1, pipe.get());
    EXPECT_NE(std::string(buf.data(), n).find("usage:"), std::string::npos) << b;
  }
  EXPECT_EQ(Agent("--version").text.rfind("sonomap-agent ", 0), 0u);
}

}  // namespace
