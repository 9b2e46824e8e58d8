#include "robot_agent/sim/scenario.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "tests/unit/sim/sim_test_util.h"

namespace sonomap::sim {
namespace {

using testing::FreeField;
namespace json = boost::json;

std::string ErrorOf(const json::object& o) {
  auto s = ParseScenario(json::serialize(o));
  return s.ok() ? "(no error)" : s.message();
}

TEST(ScenarioTest, EveryShippedScenarioLoads) {
  int count = 0;
  for (const auto& entry : std::filesystem::directory_iterator("robot_agent/scenarios")) {
    if (entry.path().extension() != ".json") continue;
    auto s = LoadScenario(entry.path().string());
    ASSERT_TRUE(s.ok()) << s.message();
    EXPECT_FALSE(s->sources.empty()) << entry.path();
    EXPECT_FALSE(s->robot.array.microphones.empty());
    ++count;
  }
  EXPECT_GE(count, 11);
}

TEST(ScenarioTest, ReadsCorridorFieldsWithUnitsConverted) {
  auto s = LoadScenario("robot_agent/scenarios/corridor-3src.json");
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(s->name, "corridor-3src");
  EXPECT_EQ(s->walls.size(), 2u);
  EXPECT_TRUE(s->walls[0].closed);
  EXPECT_FALSE(s->walls[0].height.has_value());
  ASSERT_EQ(s->sources.size(), 3u);
  EXPECT_NEAR(s->sources[0].orientation, kPi / 2, 1e-12);  // 90 degrees
  EXPECT_EQ(s->sources[0].directivity.kind, Directivity::Kind::kCardioid);
  EXPECT_EQ(s->sources[1].signal.kind, Signal::Kind::kComputerFan);
  ASSERT_EQ(s->robot.array.microphones.size(), 16u);
  EXPECT_NEAR(s->robot.array.microphones[0].head<2>().norm(), 0.155, 1e-12);
  EXPECT_NEAR(s->robot.array.microphones[4].y(), 0.155, 1e-12);  // counter-clockwise from +x
  EXPECT_NEAR(s->robot.lasers[1].pose.theta, kPi, 1e-12);
  ASSERT_TRUE(s->acoustics.floor_ceiling);
  EXPECT_DOUBLE_EQ(s->acoustics.floor_ceiling->ceiling_height, 2.7);
}

TEST(ScenarioTest, DefaultsForOptionalKeys) {
  json::object o = FreeField();
  o["world"].as_object()["walls"] = json::parse(R"([{"points": [[0, 1], [2, 1]], "acoustic": "reflective"}])");
  const Scenario s = testing::Parse(o);
  ASSERT_EQ(s.walls.size(), 1u);
  EXPECT_DOUBLE_EQ(s.walls[0].absorption, 0.02);  // reflective: 0.02 unless given
  EXPECT_DOUBLE_EQ(s.walls[0].thickness, 0.1);
  EXPECT_TRUE(s.walls[0].laser_visible);
  EXPECT_TRUE(s.sources[0].ActiveAt(1e6));
}

TEST(ScenarioTest, WrongTypeNamesPathAndValue) {
  json::object o = FreeField();
  json::array& sources = o["sources"].as_array();
  sources.push_back(sources[0]);
  sources.push_back(sources[0]);
  sources[1].as_object()["id"] = "S2";
  sources[2].as_object()["id"] = "S3";
  sources[2].as_object()["level_db"] = "loud";
  EXPECT_EQ(ErrorOf(o), "sources[2].level_db: expected a number, got \"loud\"");
}

TEST(ScenarioTest, UnknownKeysAreErrors) {
  json::object o = FreeField();
  o["robot"].as_object()["sped"] = 0.5;
  EXPECT_EQ(ErrorOf(o), "robot.sped: unknown key");
  o = FreeField();
  o["colour"] = "blue";
  EXPECT_EQ(ErrorOf(o), "colour: unknown key");
}

TEST(ScenarioTest, RangeErrorsNameTheKey) {
  json::object o = FreeField();
  o["sources"].as_array()[0].as_object()["position"] = json::array{11, 0};
  EXPECT_EQ(ErrorOf(o), "sources[0].position: outside world.bounds");

  o = FreeField();
  o["robot"].as_object()["path"] = json::array{};
  EXPECT_EQ(ErrorOf(o), "robot.path: expected at least one waypoint");

  o = FreeField();
  o["robot"].as_object()["speed"] = -1;
  EXPECT_EQ(ErrorOf(o), "robot.speed: expected a speed in (0, 5] m/s, got -1");

  o = FreeField();
  o["robot"].as_object()["array"].as_object()["fs"] = 0;
  EXPECT_EQ(ErrorOf(o), "robot.array.fs: expected a sampling rate in [1000, 384000] Hz, got 0");

  o = FreeField();
  o["sources"].as_array()[0].as_object()["directivity"] = "hypercardioid";
  EXPECT_EQ(ErrorOf(o), "sources[0].directivity: expected one of omni, cardioid, supercardioid, got \"hypercardioid\"");

  o = FreeField();
  o["format"] = "sonomap-scenario/2";
  EXPECT_EQ(ErrorOf(o), "format: expected \"sonomap-scenario/1\", got \"sonomap-scenario/2\"");

  o = FreeField();
  o["world"].as_object()["walls"] = json::parse(R"([{"points": [[0, 1]]}])");
  EXPECT_EQ(ErrorOf(o), "world.walls[0].points: expected at least 2 points");

  o = FreeField();
  o["processing"].as_object()["band_hz"] = json::array{1000, 30000};
  EXPECT_EQ(ErrorOf(o), "processing.band_hz[1]: expected at most fs/2 = 24000 Hz, got 30000");

  o = FreeField();
  o["robot"].as_object().erase("start");
  EXPECT_EQ(ErrorOf(o), "robot.start: missing");

  EXPECT_NE(ParseScenario("{ not json").message().find("not valid JSON"), std::string::npos);
}

TEST(ScenarioTest, FileErrorsNameTheFile) {
  const auto s = LoadScenario("/nonexistent/scenario.json");
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.message(), "/nonexistent/scenario.json: cannot open");
}

TEST(ScenarioTest, DirectivityPatterns) {
  Directivity d;
  d.kind = Directivity::Kind::kCardioid;
  EXPECT_DOUBLE_EQ(d.Gain(0), 1.0);
  EXPECT_NEAR(d.Gain(kPi / 2), 0.5, 1e-12);
  EXPECT_NEAR(d.Gain(kPi), 0.0, 1e-12);
  d.kind = Directivity::Kind::kPattern;
  d.pattern = {1.0, 0.5, 0.0, 0.5};  // at 0, 90, 180, 270 degrees
  EXPECT_NEAR(d.Gain(DegToRad(45)), 0.75, 1e-12);
  EXPECT_NEAR(d.Gain(DegToRad(-45)), 0.75, 1e-12);
  EXPECT_NEAR(d.Gain(DegToRad(180)), 0.0, 1e-12);
}

}  // namespace
}  // namespace sonomap::sim
