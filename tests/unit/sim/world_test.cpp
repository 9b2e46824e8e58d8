#include "robot_agent/sim/world.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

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

// The same 4 m x 3 m room with each wall split into 1000 collinear
// segments: a laser ray walks the obstacle index's cells, so the ranges
// must be the faces' exact distances from inside, from outside the room
// and from outside every obstacle's box, in every direction.
TEST(WorldTest, LaserRangesHoldWithThousandsOfSegments) {
  json::object o = testing::FreeField();
  o["world"].as_object()["bounds"] = json::parse("[[-1, -1], [5, 4]]");
  json::array points;
  const double corners[5][2] = {{0, 0}, {4, 0}, {4, 3}, {0, 3}, {0, 0}};
  for (int side = 0; side < 4; ++side)
    for (int i = 0; i < 1000; ++i) {
      const double f = i / 1000.0;
      points.push_back(json::array{corners[side][0] + f * (corners[side + 1][0] - corners[side][0]),
                                   corners[side][1] + f * (corners[side + 1][1] - corners[side][1])});
    }
  o["world"].as_object()["walls"] = json::array{json::object{{"points", points}, {"closed", true}, {"thickness", 0.1}}};
  o["sources"].as_array()[0].as_object()["position"] = json::array{2, 1.5};
  o["robot"].as_object()["start"] = json::array{1, 1, 0};
  o["robot"].as_object()["path"] = json::parse("[[1, 1]]");
  const World world(testing::Parse(o));
  // From p along d: the nearest of the faces' lines x, y = +-0.05, 3.95 | 2.95, 4.05 | 3.05
  // that the ray meets within the wall's extent.
  const auto expected = [](const Eigen::Vector2d& p, double angle) {
    const Eigen::Vector2d d(std::cos(angle), std::sin(angle));
    double best = std::numeric_limits<double>::infinity();
    const auto in_band = [](double v, double lo, double hi) { return v >= lo - 1e-12 && v <= hi + 1e-12; };
    for (const double x : {-0.05, 0.05, 3.95, 4.05})
      if (std::abs(d.x()) > 1e-12) {
        const double t = (x - p.x()) / d.x();
        if (t >= 0 && in_band(p.y() + t * d.y(), -0.05, 3.05)) best = std::min(best, t);
      }
    for (const double y : {-0.05, 0.05, 2.95, 3.05})
      if (std::abs(d.y()) > 1e-12) {
        const double t = (y - p.y()) / d.y();
        if (t >= 0 && in_band(p.x() + t * d.x(), -0.05, 4.05)) best = std::min(best, t);
      }
    return best;
  };
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> angle(-kPi, kPi), x(0.2, 3.8), y(0.2, 2.8), far(-20, 20);
  int rays = 0;
  for (int i = 0; i < 3000; ++i) {
    Eigen::Vector2d p = i % 3 == 0 ? Eigen::Vector2d(x(rng), y(rng))
                        : i % 3 == 1 ? Eigen::Vector2d(far(rng), far(rng))  // outside, often beyond every box
                                     : Eigen::Vector2d(x(rng), -0.5);       // just outside a wall
    if (p.x() > -0.06 && p.x() < 4.06 && p.y() > -0.06 && p.y() < 3.06 &&
        !(p.x() > 0.06 && p.x() < 3.94 && p.y() > 0.06 && p.y() < 2.94))
      continue;  // inside a wall
    const double a = angle(rng), want = expected(p, a);
    const double got = world.CastLaser(p, a, 60, 0.3);
    if (std::isinf(want)) {
      EXPECT_TRUE(std::isinf(got)) << p.transpose() << " at " << a;
    } else {
      EXPECT_NEAR(got, want, 1e-9) << p.transpose() << " at " << a;
    }
    ++rays;
  }
  EXPECT_GT(rays, 2500);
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
