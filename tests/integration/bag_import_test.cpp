// `sonomap-agent import --bag`: a simulated recording written as a real ROS 1
// bag by ROS's own tooling (recording_to_bag.py, Debian's python3-rosbag),
// imported, and replayed: the frames' scans must equal a direct replay's of
// the recording, sample for sample, and every engine's sources the same
// places. Bad bags are one clear line, and nothing is written.
//
// `sonomap-agent ros`: the same messages as the ROS node forwards them
// (sonomap-ros-stream/1, serialised by genpy as rospy sends them) give the
// replay's scans too; lost audio is a marked gap; a bad stream is one line.
// The node itself, on a real roscore, is tests/ros/ros_node_test.py.

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <boost/json.hpp>

#include "tests/read_frames.h"
#include "tests/run_command.h"
#include "tests/test_dir.h"

namespace {

namespace fs = std::filesystem;
namespace json = boost::json;
using sonomap::testing::ReadFrames;
using sonomap::testing::RunCommand;

std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

class BagImportTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = sonomap::testing::FreshTestDir("bag-import"); }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  // A recording of `seconds`, and an array file of its microphones and
  // processing at full scale `full_scale_pa`.
  void Prepare(const std::string& scenario, double seconds, double full_scale_pa = 1.0) {
    const auto rec = RunCommand(std::string(SONOMAP_AGENT) + " record --quiet --seed 5 --duration " + std::to_string(seconds) +
                                " --scenario " + scenario + " --out " + Path("rec"));
    ASSERT_EQ(rec.code, 0) << rec.text;
    const json::object meta = json::parse(ReadText(Path("rec/meta.json"))).as_object();
    json::object processing;
    for (const auto& [k, v] : meta.at("processing").as_object())
      if (!v.is_null()) processing[k] = v;
    json::object array{{"format", "sonomap-array/1"}, {"name", "recording's"}, {"fs", meta.at("fs")},
                       {"full_scale_pa", full_scale_pa}, {"microphones", meta.at("microphones")}, {"processing", processing}};
    std::ofstream(Path("array.json")) << json::serialize(array);
    const auto& p = meta.at("start_pose").as_array();
    start_pose_ = std::to_string(p[0].to_number<double>()) + "," + std::to_string(p[1].to_number<double>()) + "," +
                  std::to_string(p[2].to_number<double>());
  }
  sonomap::testing::CommandOutput ToBag(const std::string& bag, const std::string& flags) {
    return RunCommand("/usr/bin/python3 tests/integration/recording_to_bag.py " + Path("rec") + " " + Path(bag) + " " + flags);
  }
  sonomap::testing::CommandOutput Import(const std::string& bag, const std::string& out, const std::string& flags = "") {
    return RunCommand(std::string(SONOMAP_AGENT) + " import --quiet --bag " + Path(bag) + " --out " + Path(out) + " --array " +
                      Path("array.json") + " --start-pose " + start_pose_ + " " + flags);
  }

  // The frames of `other` against a replay's: the same times, the same scans
  // byte for byte (the same samples: F32LE at full scale 1 is exact), and
  // poses to the particle filter's noise (a bag or a stream has no seed, so
  // its draws differ).
  static void ExpectTheReplaysScans(const std::string& replay, const std::string& other, size_t at_least) {
    const auto a = ReadFrames(replay);
    const auto b = ReadFrames(other);
    ASSERT_EQ(a.size(), b.size());
    ASSERT_GE(a.size(), at_least);
    EXPECT_EQ(a.front().hello().started_at_unix_ns(), b.front().hello().started_at_unix_ns());
    for (size_t i = 1; i + 1 < a.size(); ++i) {
      const auto& fa = a[i].frame();
      const auto& fb = b[i].frame();
      ASSERT_EQ(fa.time_unix_ns(), fb.time_unix_ns()) << "frame " << i;
      ASSERT_EQ(fa.audio_scans_size(), fb.audio_scans_size());
      for (int s = 0; s < fa.audio_scans_size(); ++s)
        ASSERT_EQ(fa.audio_scans(s).SerializeAsString(), fb.audio_scans(s).SerializeAsString()) << "frame " << i << " scan " << s;
      EXPECT_NEAR(fa.pose().pose().x(), fb.pose().pose().x(), 0.02) << "frame " << i;
      EXPECT_NEAR(fa.pose().pose().y(), fb.pose().pose().y(), 0.02) << "frame " << i;
    }
  }

  fs::path dir_;
  std::string start_pose_;
};

TEST_F(BagImportTest, ABagOfARecordingMapsAsItsReplay) {
  ASSERT_NO_FATAL_FAILURE(Prepare("robot_agent/scenarios/room-1src.json", 12));
  const auto bag = ToBag("run.bag", "--compression bz2");
  ASSERT_EQ(bag.code, 0) << bag.text;
  const auto imported = Import("run.bag", "imp", "--map " + Path("rec/map.yaml"));
  ASSERT_EQ(imported.code, 0) << imported.text;
  EXPECT_NE(imported.text.find("12.0 s of audio from /audio"), std::string::npos) << imported.text;
  EXPECT_NE(imported.text.find("clock drift +0.0 ppm"), std::string::npos) << imported.text;
  const auto inspect = RunCommand(std::string(SONOMAP_AGENT) + " inspect --quiet --recording " + Path("imp"));
  ASSERT_EQ(inspect.code, 0) << inspect.text;

  for (const auto& [rec, out] : {std::pair{"rec", "a.frames"}, {"imp", "b.frames"}}) {
    const auto replay = RunCommand(std::string(SONOMAP_AGENT) + " replay --quiet --recording " + Path(rec) + " --out " + Path(out));
    ASSERT_EQ(replay.code, 0) << replay.text;
  }
  ASSERT_NO_FATAL_FAILURE(ExpectTheReplaysScans(Path("a.frames"), Path("b.frames"), 100));
  // Every engine's sources in the same places (to 0.15 m: two map cells of
  // the coarsest engine).
  for (const auto& [frames, out] : {std::pair{"a.frames", "sa"}, {"b.frames", "sb"}}) {
    const auto sources = RunCommand(std::string(SONOMAP_AGENT) + " sources --quiet " + Path(frames) + " --out " + Path(out));
    ASSERT_EQ(sources.code, 0) << sources.text;
  }
  size_t compared = 0;
  for (const auto& entry : fs::directory_iterator(Path("sa"))) {
    const std::string name = entry.path().filename().string();
    if (name.size() < 13 || name.substr(name.size() - 13) != ".sources.json") continue;
    const auto sa = json::parse(ReadText(entry.path().string())).as_array();
    const auto sb = json::parse(ReadText(Path("sb/" + name))).as_array();
    ASSERT_EQ(sa.size(), sb.size()) << name;
    for (size_t k = 0; k < sa.size(); ++k) {
      const double dx = sa[k].at("x").to_number<double>() - sb[k].at("x").to_number<double>();
      const double dy = sa[k].at("y").to_number<double>() - sb[k].at("y").to_number<double>();
      EXPECT_LT(std::hypot(dx, dy), 0.15) << name << " source " << k;
      ++compared;
    }
  }
  EXPECT_GE(compared, 3u);  // the room's source, found by several engines
}

// Odometry as /tf, the first laser mounted upside down with its rays
// reversed, lz4 chunks, 16-bit audio at 20 Pa full scale, the map from /map:
// the same recording comes out, to the 16-bit quantisation of the audio.
TEST_F(BagImportTest, TfOdometryAFlippedLaserLz4SixteenBitAudioAndTheBagsMap) {
  ASSERT_NO_FATAL_FAILURE(Prepare("robot_agent/scenarios/corridor-3src.json", 4, 20.0));
  const auto bag = ToBag("run.bag", "--compression lz4 --odom-tf --flip-laser --format S16LE --full-scale 20 --map-topic");
  ASSERT_EQ(bag.code, 0) << bag.text;
  const auto imported = Import("run.bag", "imp");
  ASSERT_EQ(imported.code, 0) << imported.text;
  EXPECT_NE(imported.text.find("from /tf odom -> base_link; map: /map"), std::string::npos) << imported.text;
  EXPECT_NE(imported.text.find("S16LE"), std::string::npos) << imported.text;
  const auto inspect = RunCommand(std::string(SONOMAP_AGENT) + " inspect --quiet --recording " + Path("imp"));
  ASSERT_EQ(inspect.code, 0) << inspect.text;
  // Each laser's sweeps, ray for ray, and where it is mounted.
  const json::object rec = json::parse(ReadText(Path("rec/meta.json"))).as_object();
  const json::object imp = json::parse(ReadText(Path("imp/meta.json"))).as_object();
  ASSERT_EQ(rec.at("lasers").as_array().size(), imp.at("lasers").as_array().size());
  for (size_t l = 0; l < rec.at("lasers").as_array().size(); ++l) {
    const auto& lr = rec.at("lasers").as_array()[l].as_object();
    const auto it = std::find_if(imp.at("lasers").as_array().begin(), imp.at("lasers").as_array().end(), [&](const json::value& v) {
      return v.at("name").as_string() == "scan_" + std::string(lr.at("name").as_string());
    });
    ASSERT_NE(it, imp.at("lasers").as_array().end()) << lr.at("name");
    const auto& li = it->as_object();
    // LaserScan's angles are float32: 1e-7 rad.
    for (int k = 0; k < 3; ++k)
      EXPECT_NEAR(lr.at("pose").as_array()[k].to_number<double>(), li.at("pose").as_array()[k].to_number<double>(), k < 2 ? 1e-9 : 1e-4)
          << lr.at("name") << " pose[" << k << "]";
    EXPECT_NEAR(lr.at("fov_deg").to_number<double>(), li.at("fov_deg").to_number<double>(), 1e-4);
    EXPECT_NEAR(lr.at("height").to_number<double>(), li.at("height").to_number<double>(), 1e-9);
    std::istringstream a(ReadText(Path("rec/" + std::string(lr.at("file").as_string()))));
    std::istringstream b(ReadText(Path("imp/" + std::string(li.at("file").as_string()))));
    std::string la, lb;
    size_t rows = 0;
    while (std::getline(a, la)) {
      ASSERT_TRUE(std::getline(b, lb)) << "row " << rows;
      ASSERT_EQ(la.substr(la.find(',')), lb.substr(lb.find(','))) << lr.at("name") << " row " << rows;
      ++rows;
    }
    EXPECT_FALSE(std::getline(b, lb));
    EXPECT_GT(rows, 100u);
  }
  // The map's cells, from /map, as map.pgm held them.
  EXPECT_EQ(ReadText(Path("rec/map.pgm")), ReadText(Path("imp/map.pgm")));
  // The audio's scans: the same peaks to 16-bit quantisation (the scenario's sources are 30 dB above it).
  for (const auto& [r, out] : {std::pair{"rec", "a.frames"}, {"imp", "b.frames"}}) {
    const auto replay = RunCommand(std::string(SONOMAP_AGENT) + " replay --quiet --recording " + Path(r) + " --out " + Path(out));
    ASSERT_EQ(replay.code, 0) << replay.text;
  }
  const auto fa = ReadFrames(Path("a.frames"));
  const auto fb = ReadFrames(Path("b.frames"));
  ASSERT_EQ(fa.size(), fb.size());
  size_t peaks = 0, same = 0;
  for (size_t i = 1; i + 1 < fa.size(); ++i)
    for (int s = 0; s < fa[i].frame().audio_scans_size(); ++s) {
      const auto& sa = fa[i].frame().audio_scans(s);
      const auto& sb = fb[i].frame().audio_scans(s);
      if (sa.peaks_size() == 0 || sb.peaks_size() == 0) continue;
      ++peaks;
      if (std::abs(sa.peaks(0).azimuth() - sb.peaks(0).azimuth()) < 0.02) ++same;
    }
  EXPECT_GT(peaks, 40u);
  EXPECT_GE(same, peaks * 95 / 100) << same << " of " << peaks;
}

TEST_F(BagImportTest, ABadBagIsOneClearLineAndNothingIsWritten) {
  ASSERT_NO_FATAL_FAILURE(Prepare("robot_agent/scenarios/room-1src.json", 3));
  const std::string map = "--map " + Path("rec/map.yaml");
  struct Case {
    std::string name, bag_flags, import_flags, expected;
  };
  const std::vector<Case> cases = {
      {"cut", "--cut 0.6", map, ": cut short: its index starts at byte "},
      {"unindexed", "--unindexed", map, ": the bag is not indexed (its recording did not end cleanly): run `rosbag reindex "},
      {"no audio", "--no-audio", map, ": no audio: the bag has no audio_common_msgs/AudioData or AudioDataStamped topic"},
      {"no map", "", "", ": no map: the bag has no nav_msgs/OccupancyGrid topic; give the site's with --map FILE.yaml"},
      {"stamps back", "--stamps-back", map, ": topic /scan_front: message 21: stamped 1"},
      {"8 channels, with AudioInfo", "--channels 8", map,
       ": topic /audio_info: message 1: the audio has 8 channels, the array file needs 16"},
      {"8 channels, no AudioInfo", "--channels 8 --no-info", map + " --audio-format F32LE",
       ": topic /audio: its stamps span 2.987 s for 1.493 s of samples at 48000 Hz in 16 channels: not the array file's "
       "rate or channel count (to 1 %)"},
      {"no format", "--no-info", map, ": topic /audio: no audio_common_msgs/AudioInfo says the samples' format; give --audio-format"},
      {"lost audio", "--drop-audio 40", map, ": topic /audio: message 40: stamped 21.3 ms later than its samples follow message 39's: audio was lost there"},
      {"a topic that is not there", "", map + " --scan /front", ": --scan /front: the bag has no such topic"},
      {"a topic of another type", "", map + " --odom /scan_front", ": --odom /scan_front: is a sensor_msgs/LaserScan topic"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    const auto bag = ToBag("bad.bag", c.bag_flags);
    ASSERT_EQ(bag.code, 0) << bag.text;
    fs::remove_all(Path("out"));
    const auto out = Import("bad.bag", "out", c.import_flags);
    EXPECT_EQ(out.code, 1) << out.text;
    EXPECT_NE(out.text.find(c.expected), std::string::npos) << out.text;
    EXPECT_EQ(std::count(out.text.begin(), out.text.end(), '\n'), 1) << out.text;
    EXPECT_EQ(out.text.rfind("sonomap-agent import: " + Path("bad.bag") + ": ", 0), 0u) << out.text;
    EXPECT_FALSE(fs::exists(Path("out"))) << "a failed import left " << Path("out");
    for (const auto& e : fs::directory_iterator(dir_))
      EXPECT_EQ(e.path().filename().string().find("out"), std::string::npos) << "left " << e.path();
  }
}

TEST_F(BagImportTest, TheRosNodesStreamGivesTheScansOfAReplay) {
  ASSERT_NO_FATAL_FAILURE(Prepare("robot_agent/scenarios/room-1src.json", 6));
  for (const auto& [name, flags] : {std::pair{"run.stream", "--stream"}, {"gap.stream", "--stream --drop-audio 100"}}) {
    const auto stream = ToBag(name, flags);
    ASSERT_EQ(stream.code, 0) << stream.text;
  }
  const std::string common = " --array " + Path("array.json") + " --map " + Path("rec/map.yaml") + " --start-pose " +
                             start_pose_ + " --scan /scan_front,/scan_back --odom /odom --quiet";
  const auto ros = RunCommand(std::string(SONOMAP_AGENT) + " ros --input " + Path("run.stream") + common + " --out " +
                              Path("ros.frames") + " --csv-out " + Path("ros.csv"));
  ASSERT_EQ(ros.code, 0) << ros.text;
  EXPECT_NE(ros.text.find("0 dropped, 0 gaps (0.000 s of audio lost)"), std::string::npos) << ros.text;
  const auto replay = RunCommand(std::string(SONOMAP_AGENT) + " replay --quiet --recording " + Path("rec") + " --out " +
                                 Path("replay.frames"));
  ASSERT_EQ(replay.code, 0) << replay.text;
  ASSERT_NO_FATAL_FAILURE(ExpectTheReplaysScans(Path("replay.frames"), Path("ros.frames"), 50));
  const auto a = ReadFrames(Path("replay.frames"));
  const auto b = ReadFrames(Path("ros.frames"));
  // The CSV lines the node publishes: one per frame and method, t since the epoch.
  const std::string csv = ReadText(Path("ros.csv"));
  EXPECT_EQ(csv.rfind("seq,t,x,y,theta_deg,method,peaks_deg\n", 0), 0u);
  EXPECT_EQ(static_cast<size_t>(std::count(csv.begin(), csv.end(), '\n')), 1 + 2 * (b.size() - 2));

  // Message 100 of the audio lost: a gap of its length, marked; the frames skip it.
  const auto gap = RunCommand(std::string(SONOMAP_AGENT) + " ros --input " + Path("gap.stream") + common + " --out " +
                              Path("gap.frames"));
  ASSERT_EQ(gap.code, 0) << gap.text;
  EXPECT_NE(gap.text.find("0.021 s of audio lost on /audio at 2.1 s; the frames skip it"), std::string::npos) << gap.text;
  EXPECT_NE(gap.text.find("1 gaps (0.021 s of audio lost)"), std::string::npos) << gap.text;
  EXPECT_LT(ReadFrames(Path("gap.frames")).size(), a.size());
}

TEST_F(BagImportTest, ABadRosStreamIsOneClearLine) {
  ASSERT_NO_FATAL_FAILURE(Prepare("robot_agent/scenarios/room-1src.json", 2));
  const std::string common = " --array " + Path("array.json") + " --map " + Path("rec/map.yaml") + " --start-pose " +
                             start_pose_ + " --odom /odom --quiet";
  struct Case {
    std::string name, stream_flags, flags, expected;
  };
  const std::vector<Case> cases = {
      {"not a stream", "", " --scan /scan_front", "sonomap-agent ros: " + Path("bad.stream") +
                                                      ": not a sonomap-ros-stream/1 (it does not start with \"#SONOMAP-ROS-STREAM/1\")"},
      {"no audio", "--stream --no-audio", " --scan /scan_front",
       "sonomap-agent ros: " + Path("bad.stream") + ": the stream ended before the run could start: still waiting for the audio's format on /audio_info, audio on /audio"},
      {"a laser that never scans", "--stream", " --scan /scan_front,/scan_side",
       "still waiting for two scans on /scan_side"},
      {"8 channels", "--stream --channels 8", " --scan /scan_front",
       "sonomap-agent ros: " + Path("bad.stream") + ": topic /audio_info: message 1: the audio has 8 channels, the array file needs 16"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    const auto made = ToBag("bad.stream", c.stream_flags);
    ASSERT_EQ(made.code, 0) << made.text;
    const auto out = RunCommand(std::string(SONOMAP_AGENT) + " ros --input " + Path("bad.stream") + common + c.flags + " --out " +
                                Path("bad.frames"));
    EXPECT_EQ(out.code, 1) << out.text;
    EXPECT_NE(out.text.find(c.expected), std::string::npos) << out.text;
    EXPECT_EQ(std::count(out.text.begin(), out.text.end(), '\n'), 2) << out.text;  // "waiting for the setup", and the error
    EXPECT_FALSE(fs::exists(Path("bad.frames")));
  }
}

}  // namespace
