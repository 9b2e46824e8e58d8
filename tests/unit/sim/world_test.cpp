#include "robot_agent/sim/world.h"

#include <gtest/gtest.h>

#include "tests/unit/sim/sim_test_util.h"

namespace sonomap::sim {
namespace {

namespace json = boost::json;

// A closed 4 m x 3 m room (walls 0.1 m thick, centre lines on x = 0, 4 and
// y = 0, 3), a low wall (0.4 m) across part of it, and a source body.
Scenario Room() {
  json::object o = testing::FreeField();
  o["world"].as_object()["bounds"] = json::parse("[[-1, -1], [5, 4]]");
  o["world"].as_object()["walls"] = json::parse(R"([
    {"points": [[0, 0], [4, 0], [4, 3], [0, 3]], "closed": true, "thickness": 0.1},
    {"points": [[2.5, 0.5], [2.5, 1.5]], "thickness": 0.1, "height": 0.4}])");
  o["sources"].as_array()[0].as_object()["position"] = json::array{3.5, 2.5};
  o["sources"].as_array()[0].as_object()["body"] = json::array{0.2, 0.2};
  o["robot"].as_object()["start"] = json::array{1, 1, 0};
  o["robot"].as_object()["path"] = json::parse("[[1, 1]]");
  o["robot"].as_object()["lasers"] = json::parse(R"([{"name": "front", "height": 0.3}])");
  return testing::Parse(o);
}

TEST(WorldTest, LaserRangesMatchTheWallFaces) {
  const World world(Room());
  const Eigen::Vector2d p(1.0, 1.0);
  EXPECT_NEAR(world.CastLaser(p, kPi, 30, 0.3), 0.95, 1e-9);        // face of x = 0 at 0.05
  EXPECT_NEAR(world.CastLaser(p, -kPi / 2, 30, 0.3), 0.95, 1e-9);   // y = 0
  EXPECT_NEAR(world.CastLaser(p, kPi / 2, 30, 0.3), 1.95, 1e-9);    // y = 3
  EXPECT_NEAR(world.CastLaser(p, 0, 30, 0.3), 1.45, 1e-9);          // low wall face at x = 2.45
  const double a = std::atan2(1.5, 3.0);  // toward (4, 2.5): past the low wall's end, below the body
  EXPECT_NEAR(world.CastLaser(p, a, 30, 0.3), 2.95 / std::cos(a), 1e-9);
  EXPECT_TRUE(std::isinf(world.CastLaser(p, kPi, 0.5, 0.3)));      // beyond max range
}

TEST(WorldTest, LowWallsAreSeenOnlyBelowTheirTop) {
  const World world(Room());
  const Eigen::Vector2d p(1.0, 1.0);
  EXPECT_NEAR(world.CastLaser(p, 0, 30, 0.3), 1.45, 1e-9);
  EXPECT_NEAR(world.CastLaser(p, 0, 30, 0.5), 2.95, 1e-9);  // passes over: the far wall
}

TEST(WorldTest, SourceBodiesStopLasers) {
  const World world(Room());
  // The body is 0.2 x 0.2 around (3.5, 2.5); from (3.5, 1.0) looking +y its face is at y = 2.4.
  EXPECT_NEAR(world.CastLaser({3.5, 1.0}, kPi / 2, 30, 0.3), 1.4, 1e-9);
}

TEST(WorldTest, PriorMapIsFreeInsideOccupiedOnWallsUnknownOutside) {
  const World world(Room());
  const OccupancyGrid& map = world.prior_map();
  EXPECT_EQ(map.width(), 120);
  EXPECT_EQ(map.height(), 100);
  EXPECT_EQ(map.at(map.WorldToCell({1.0, 1.0})), Cell::kFree);
  EXPECT_EQ(map.at(map.WorldToCell({3.0, 2.0})), Cell::kFree);
  EXPECT_EQ(map.at(map.WorldToCell({0.01, 1.0})), Cell::kOccupied);
  EXPECT_EQ(map.at(map.WorldToCell({2.51, 1.0})), Cell::kOccupied);  // low wall, seen by the 0.3 m laser
  EXPECT_EQ(map.at(map.WorldToCell({3.42, 2.5})), Cell::kOccupied);  // source body's edge
  EXPECT_EQ(map.at(map.WorldToCell({3.48, 2.48})), Cell::kUnknown);  // its inside: no laser sees it
  EXPECT_EQ(map.at(map.WorldToCell({-0.5, 1.0})), Cell::kUnknown);  // outside the room
  EXPECT_EQ(map.at(map.WorldToCell({4.6, 3.6})), Cell::kUnknown);
  // The occupancy grid agrees with the geometry: grid ray casts land within a cell of the laser.
  for (double deg = 0; deg < 360; deg += 10) {
    const double a = DegToRad(deg);
    const auto hit = map.CastRay({1.0, 1.0}, a, 30);
    ASSERT_TRUE(hit) << deg;
    EXPECT_NEAR(hit->range, world.CastLaser({1.0, 1.0}, a, 30, 0.3), 0.05 * 1.5) << deg;
  }
}

TEST(WorldTest, TransparentWallsAreNotAcoustic) {
  json::object o = testing::FreeField();
  o["world"].as_object()["walls"] = json::parse(R"([
    {"points": [[0, 1], [2, 1]], "acoustic": "transparent"},
    {"points": [[0, 2], [2, 2], [2, 3]], "acoustic": "opaque", "absorption": 0.36}])");
  const World world(testing::Parse(o));
  ASSERT_EQ(world.acoustic_walls().size(), 2u);  // the opaque polyline's two segments
  EXPECT_NEAR(world.acoustic_walls()[0].reflection_gain, 0.8, 1e-12);
}

}  // namespace
}  // namespace sonomap::sim
