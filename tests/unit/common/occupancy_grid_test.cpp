#include "common/occupancy_grid.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "common/pose2.h"

namespace sonomap {
namespace {

// A 4 m x 3 m grid at 5 cm, origin (-1, -0.5), with a vertical wall whose
// cells span x in [2.0, 2.1).
OccupancyGrid GridWithVerticalWall() {
  OccupancyGrid grid(80, 60, 0.05, {-1.0, -0.5}, Cell::kFree);
  for (int y = 0; y < grid.height(); ++y) {
    grid.set(grid.WorldToCell({2.025, -0.5 + 0.05 * y + 0.025}), Cell::kOccupied);
    grid.set(grid.WorldToCell({2.075, -0.5 + 0.05 * y + 0.025}), Cell::kOccupied);
  }
  return grid;
}

TEST(OccupancyGridTest, WorldCellConversions) {
  const OccupancyGrid grid(10, 20, 0.1, {-1.0, 2.0});
  EXPECT_EQ(grid.WorldToCell({-1.0, 2.0}), (CellIndex{0, 0}));
  EXPECT_EQ(grid.WorldToCell({-0.95, 2.19}), (CellIndex{0, 1}));
  EXPECT_EQ(grid.WorldToCell({-1.01, 2.0}), (CellIndex{-1, 0}));
  EXPECT_TRUE(grid.CellCenter({3, 4}).isApprox(Eigen::Vector2d(-0.65, 2.45)));
  EXPECT_EQ(grid.WorldToCell(grid.CellCenter({7, 13})), (CellIndex{7, 13}));
}

TEST(OccupancyGridTest, RayHitsWallAtAnalyticRange) {
  const OccupancyGrid grid = GridWithVerticalWall();
  const Eigen::Vector2d from(0.5, 1.0);  // grid spans y in [-0.5, 2.5)
  // Straight at the wall face x = 2.0.
  auto hit = grid.CastRay(from, 0.0, 10.0);
  ASSERT_TRUE(hit);
  EXPECT_NEAR(hit->range, 1.5, 1e-9);
  // At an angle a the face is 1.5 / cos(a) away, as long as the hit stays in the grid.
  for (double deg : {-40.0, -25.0, -10.0, 5.0, 20.0, 35.0, 44.0}) {
    const double a = DegToRad(deg);
    hit = grid.CastRay(from, a, 10.0);
    ASSERT_TRUE(hit) << deg;
    EXPECT_NEAR(hit->range, 1.5 / std::cos(a), 1e-9) << deg;
    EXPECT_NEAR(grid.CellCenter(hit->cell).x(), 2.025, 1e-9) << deg;
  }
}

TEST(OccupancyGridTest, RayRespectsMaxRangeAndGridEdge) {
  const OccupancyGrid grid = GridWithVerticalWall();
  EXPECT_FALSE(grid.CastRay({0.5, 0.5}, 0.0, 1.49));
  EXPECT_TRUE(grid.CastRay({0.5, 0.5}, 0.0, 1.51));
  EXPECT_FALSE(grid.CastRay({0.5, 0.5}, kPi, 100.0));   // leaves the grid: nothing
  EXPECT_FALSE(grid.CastRay({-5.0, 0.5}, 0.0, 100.0));  // starts outside
}

TEST(OccupancyGridTest, RayStartingInsideObstacleHitsAtZero) {
  const OccupancyGrid grid = GridWithVerticalWall();
  const auto hit = grid.CastRay({2.05, 0.0}, 1.0, 5.0);
  ASSERT_TRUE(hit);
  EXPECT_EQ(hit->range, 0.0);
}

TEST(OccupancyGridTest, UnknownCellsBlockOnlyWhenAsked) {
  OccupancyGrid grid(20, 20, 0.1, {0, 0}, Cell::kFree);
  grid.set({10, 5}, Cell::kUnknown);
  EXPECT_FALSE(grid.CastRay({0.05, 0.55}, 0.0, 5.0));
  const auto hit = grid.CastRay({0.05, 0.55}, 0.0, 5.0, /*unknown_blocks=*/true);
  ASSERT_TRUE(hit);
  EXPECT_NEAR(hit->range, 0.95, 1e-9);
}

// A circular room: the ray from the centre must stop within one cell
// diagonal of the analytic radius in every direction.
TEST(OccupancyGridTest, RayInCircularRoomMatchesRadius) {
  OccupancyGrid grid(200, 200, 0.05, {-5, -5}, Cell::kFree);
  constexpr double kRadius = 3.0;
  for (int y = 0; y < grid.height(); ++y)
    for (int x = 0; x < grid.width(); ++x)
      if (grid.CellCenter({x, y}).norm() >= kRadius) grid.set({x, y}, Cell::kOccupied);
  for (int i = 0; i < 360; i += 7) {
    const auto hit = grid.CastRay({0.01, 0.02}, DegToRad(i), 10.0);
    ASSERT_TRUE(hit);
    EXPECT_NEAR(hit->range, kRadius, 0.05 * std::sqrt(2.0)) << i;
  }
}

// Diagonal rays through exact cell corners must not skip a blocking cell.
TEST(OccupancyGridTest, DiagonalRayThroughCorners) {
  OccupancyGrid grid(10, 10, 1.0, {0, 0}, Cell::kFree);
  grid.set({5, 5}, Cell::kOccupied);
  const auto hit = grid.CastRay({0.5, 0.5}, kPi / 4, 20.0);
  ASSERT_TRUE(hit);
  EXPECT_EQ(hit->cell, (CellIndex{5, 5}));
  EXPECT_NEAR(hit->range, 4.5 * std::sqrt(2.0), 1e-9);
}

// Two maps of one room agree both ways; the same room shifted by 0.5 m (a
// map in another frame), or a room of another shape, does not.
TEST(OccupiedAgreementTest, SameWallsAgreeShiftedOrOtherWallsDoNot) {
  const auto room = [](double x0, double y0, double w, double h) {
    OccupancyGrid g(200, 200, 0.05, {-2, -2}, Cell::kUnknown);
    for (int y = 0; y < g.height(); ++y)
      for (int x = 0; x < g.width(); ++x) {
        const Eigen::Vector2d p = g.CellCenter({x, y});
        const bool inside = p.x() > x0 && p.x() < x0 + w && p.y() > y0 && p.y() < y0 + h;
        const bool wall = inside && (p.x() < x0 + 0.1 || p.x() > x0 + w - 0.1 || p.y() < y0 + 0.1 || p.y() > y0 + h - 0.1);
        if (inside) g.set({x, y}, wall ? Cell::kOccupied : Cell::kFree);
      }
    return g;
  };
  const OccupancyGrid a = room(0, 0, 6, 5), same = room(0, 0, 6, 5), shifted = room(0.5, 0.5, 6, 5), smaller = room(0, 0, 4, 3);
  EXPECT_DOUBLE_EQ(OccupiedAgreement(a, same, 0.1), 1.0);
  EXPECT_LT(OccupiedAgreement(a, shifted, 0.1), 0.25);
  // The smaller room's walls: two sides lie on a's, two cross a's free space.
  EXPECT_GT(OccupiedAgreement(smaller, a, 0.1), 0.4);
  EXPECT_LT(OccupiedAgreement(smaller, a, 0.1), 0.6);
  // Where a is known, a's walls are found in the smaller room only on the shared sides.
  EXPECT_LT(OccupiedAgreement(a, smaller, 0.1, &a), 0.6);
  // Only cells known in `within` count: none of a's walls are where an empty map is known.
  const OccupancyGrid empty(10, 10, 0.05, {50, 50}, Cell::kUnknown);
  EXPECT_DOUBLE_EQ(OccupiedAgreement(a, smaller, 0.1, &empty), 1.0);
  EXPECT_DOUBLE_EQ(OccupiedAgreement(empty, a, 0.1), 1.0);  // no walls at all
}

}  // namespace
}  // namespace sonomap
