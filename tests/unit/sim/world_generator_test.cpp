#include "robot_agent/sim/world_generator.h"

#include <gtest/gtest.h>

#include <boost/json.hpp>
#include <cmath>
#include <map>
#include <set>

#include "robot_agent/sim/scenario.h"

namespace sonomap::sim {
namespace {

namespace json = boost::json;

// Every draw is a valid scenario (the validator: drivable, collision-free,
// each field in range), the same seed gives the same world, and the draws
// cover what the distribution states: every class, every array kind, 1 to
// 6 sources at least 1.2 m apart, sources that switch, a band below the
// array's spatial aliasing.
TEST(WorldGeneratorTest, DrawsValidWorldsThatCoverTheDistribution) {
  std::map<std::string, int> classes, arrays;
  std::set<size_t> source_counts;
  int switching = 0, unseen_bodies = 0, audible = 0, sources = 0;
  for (uint64_t seed = 0; seed < 200; ++seed) {
    auto text = GenerateWorld(seed);
    ASSERT_TRUE(text.ok()) << "seed " << seed << ": " << text.message();
    auto again = GenerateWorld(seed);
    ASSERT_TRUE(again.ok());
    EXPECT_EQ(*text, *again) << "seed " << seed;
    auto scenario = ParseScenario(*text);
    ASSERT_TRUE(scenario.ok()) << "seed " << seed << ": " << scenario.message();
    const json::object w = json::parse(*text).as_object();
    const std::string name(w.at("name").as_string());
    classes[name.substr(10, name.rfind('-') - 10)]++;
    arrays[std::string(w.at("robot").at("array").at("type").as_string()) +
           (w.at("robot").at("array").as_object().contains("mics") ? "" : std::to_string(scenario->robot.array.microphones.size()))]++;
    source_counts.insert(scenario->sources.size());
    for (size_t i = 0; i < scenario->sources.size(); ++i) {
      const auto& a = scenario->sources[i];
      if (a.active.size() != 1 || a.active[0].start_s != 0 || a.active[0].end_s) ++switching;
      if (!a.body) ++unseen_bodies;
      ASSERT_TRUE(a.audible.has_value()) << "seed " << seed << ": every source carries its label";
      audible += *a.audible;
      ++sources;
      for (size_t j = i + 1; j < scenario->sources.size(); ++j)
        EXPECT_GE((a.position - scenario->sources[j].position).norm(), 1.2) << "seed " << seed;
    }
    // The band stays below 90 % of c / (2 d), d the closest microphone pitch.
    const auto& mics = scenario->robot.array.microphones;
    double closest = 1e9;
    for (size_t i = 0; i < mics.size(); ++i)
      for (size_t j = i + 1; j < mics.size(); ++j) closest = std::min(closest, (mics[i] - mics[j]).norm());
    const double band_max = w.at("processing").at("band_hz").as_array()[1].to_number<double>();
    EXPECT_LE(band_max, 0.9 * 343.0 / (2 * closest) + 1e-6) << "seed " << seed;
  }
  for (const auto& c : WorldClasses()) EXPECT_GT(classes[c], 20) << c;
  EXPECT_GT(arrays["circular"], 20);
  EXPECT_GT(arrays["positions16"], 20);  // the 4 x 4 grid
  int linear = 0;
  for (int m = 4; m <= 8; ++m) linear += arrays["positions" + std::to_string(m)];
  EXPECT_GT(linear, 20);
  EXPECT_EQ(source_counts.size(), 6u);
  EXPECT_GT(switching, 20);
  EXPECT_GT(unseen_bodies, 20);
  // The label separates: neither every source nor none is audible.
  std::printf("%d of %d sources audible\n", audible, sources);
  EXPECT_GT(audible, sources / 5);
  EXPECT_LT(audible, sources * 4 / 5);
}

// The label follows the physics: a source 1.5 m from a straight path is
// heard; 40 dB quieter, or behind a wall, it is not; in a room ten times as
// reverberant (a tenth of the absorption area) it is lost in the diffuse
// field; a 16-microphone array hears what one microphone cannot.
TEST(WorldGeneratorTest, TheAudibleLabelFollowsLevelLineOfSightAndReverberation) {
  std::vector<TimedPoint> path;  // along x at 1 m/s
  for (int k = 0; k <= 60; ++k) path.push_back({{0.1 * k, 0}, 0.1 * k});
  HeardSource source{{3, 1.5}, 0.5, 75, 0, 0, "omni"};
  const auto heard = [&](const HeardSource& s, const std::vector<std::array<std::array<double, 2>, 2>>& walls, double area,
                         size_t mics) -> bool { return AudibleSources({s}, walls, path, 0.5, mics, area, 40, 40)[0]; };
  EXPECT_TRUE(heard(source, {}, 50, 16));
  HeardSource quiet = source;
  quiet.level_1m = 35;
  EXPECT_FALSE(heard(quiet, {}, 50, 16));
  EXPECT_FALSE(heard(source, {{{{-1, 0.75}, {7, 0.75}}}}, 50, 16));  // a wall between path and source
  EXPECT_FALSE(heard(source, {}, 0.5, 16));
  // Direct 75 - 20 log10(1.5) = 71.5 dB against a diffuse 75 + 11 + 10 log10(4 / 20) = 79 dB
  // plus the 3 dB margin: 10.5 dB short, which 16 microphones (12 dB) make up and one does not.
  EXPECT_TRUE(heard(source, {}, 20, 16));
  EXPECT_FALSE(heard(source, {}, 20, 1));
  // Only while it sounds: switched off before the robot came within reach
  // (at 4 s it is 1 m past the source, at 1.5 s still 1.5 m short), or on
  // only after it had gone, it was never heard; on for the robot's middle
  // 2 m it was.
  HeardSource early = source, late = source, during = source;
  early.active = {{0, 1.5}};
  late.active = {{5.5, std::numeric_limits<double>::infinity()}};
  during.active = {{2, 4}};
  EXPECT_FALSE(heard(early, {}, 50, 16));
  EXPECT_FALSE(heard(late, {}, 50, 16));
  EXPECT_TRUE(heard(during, {}, 50, 16));
  // A louder source elsewhere drowns the quiet one only while it sounds.
  HeardSource loud{{30, 30}, 0.5, 95, 0, 0, "omni"};
  EXPECT_TRUE(AudibleSources({source, loud}, {}, path, 0.5, 16, 20, 40, 40)[0] == false);
  loud.active = {{100, 200}};
  EXPECT_TRUE(AudibleSources({source, loud}, {}, path, 0.5, 16, 20, 40, 40)[0]);
}

// The path as the simulator drives it: from the start through each
// waypoint, in time, at no more than the cruise speed.
TEST(WorldGeneratorTest, TheDrivenPathFollowsTheWaypointsInTime) {
  Robot robot;
  robot.start = {0, 0, 0};
  robot.speed = 0.5;
  robot.path = {Eigen::Vector2d(4, 0), Eigen::Vector2d(4, 3)};
  const auto driven = DrivenPath(robot);
  ASSERT_GT(driven.size(), 2u);
  EXPECT_NEAR(driven.back().at[0], 4, 0.1);
  EXPECT_NEAR(driven.back().at[1], 3, 0.1);
  // 7 m at 0.5 m/s, a turn and the speed-ups: 14 s and more.
  EXPECT_GT(driven.back().t_s, 14);
  EXPECT_LT(driven.back().t_s, 30);
  for (size_t k = 1; k < driven.size(); ++k)
    ASSERT_LE(std::hypot(driven[k].at[0] - driven[k - 1].at[0], driven[k].at[1] - driven[k - 1].at[1]), 0.5 * 0.05 + 1e-9);
}

TEST(WorldGeneratorTest, AClassCanBeChosenAndAnUnknownOneIsNamed) {
  for (const auto& c : WorldClasses()) {
    auto text = GenerateWorld(7, c);
    ASSERT_TRUE(text.ok()) << c << ": " << text.message();
    EXPECT_NE(text->find("\"generated-" + c + "-7\""), std::string::npos);
  }
  auto bad = GenerateWorld(7, "castle");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.message(), "--class: expected room, l_shape, corridor or rooms, got \"castle\"");
}

}  // namespace
}  // namespace sonomap::sim
