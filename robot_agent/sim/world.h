#pragma once
// The simulated world built from a Scenario: solid obstacles for the lasers
// (walls as rectangles of their thickness, source bodies as rectangles), the
// acoustic reflectors for the image-source model, and the rasterised prior
// occupancy grid the robot localises on.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "common/occupancy_grid.h"
#include "robot_agent/sim/scenario.h"

namespace sonomap::sim {

// A vertical rectangle footprint that stops laser rays.
struct Obstacle {
  std::array<Eigen::Vector2d, 4> corners;  // counter-clockwise
  std::optional<double> top;               // metres; none = floor to ceiling
  Eigen::Vector2d box_min, box_max;        // bounding box, for fast rejection
};

// One straight wall as sound sees it.
struct AcousticWall {
  Eigen::Vector2d a, b;      // centre line, world
  Eigen::Vector2d normal;    // unit, left of a->b
  double half_thickness = 0; // the faces lie at +-half_thickness along normal
  std::optional<double> top; // metres; sound passes above it
  double reflection_gain = 1;  // pressure reflection coefficient sqrt(1 - absorption)
};

class World {
 public:
  explicit World(const Scenario& scenario);

  // Range (metres) along the ray from `from` at world angle `angle` to the
  // first obstacle a laser at `laser_height` sees, or +inf beyond max_range.
  double CastLaser(const Eigen::Vector2d& from, double angle, double max_range, double laser_height) const;

  // The prior map: laser-visible obstacles rasterised at world.resolution in
  // world.bounds; free cells are those the robot can reach from its start
  // (the part the lasers can see), occupied cells those bordering them, and
  // everything else (inside walls, behind closed walls) stays unknown. A
  // wall is laser-visible when laser_visible and taller than the lowest laser.
  const OccupancyGrid& prior_map() const { return prior_map_; }

  // Opaque and reflective walls, split into straight segments; transparent
  // walls are left out (sound passes them as if they were not there).
  const std::vector<AcousticWall>& acoustic_walls() const { return acoustic_walls_; }

 private:
  void BuildPriorMap(const Scenario& scenario);
  void BuildObstacleIndex();
  int IndexCell(const Eigen::Vector2d& p, int axis) const;  // the index's column (axis 0) or row of p, clamped

  std::vector<Obstacle> obstacles_;
  // A uniform grid over the obstacles' bounding boxes: each cell lists the
  // obstacles whose box overlaps it, and a laser ray walks the cells it
  // crosses in order, so its cost follows what lies along it, not how many
  // segments the world has (a 20,000-segment wall made every ray test all).
  Eigen::Vector2d index_origin_ = Eigen::Vector2d::Zero();
  double index_cell_m_ = 1;
  int index_nx_ = 0, index_ny_ = 0;
  std::vector<std::vector<uint32_t>> index_cells_;  // row-major, y outer
  std::vector<AcousticWall> acoustic_walls_;
  OccupancyGrid prior_map_;
};

}  // namespace sonomap::sim
