#include "robot_agent/sim/world.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <queue>

namespace sonomap::sim {
namespace {

Obstacle MakeRectangle(const Eigen::Vector2d& centre, const Eigen::Vector2d& axis_u, double half_u,
                       double half_v, std::optional<double> top) {
  const Eigen::Vector2d u = axis_u.normalized();
  const Eigen::Vector2d v(-u.y(), u.x());
  Obstacle o;
  o.corners = {centre - half_u * u - half_v * v, centre + half_u * u - half_v * v,
               centre + half_u * u + half_v * v, centre - half_u * u + half_v * v};
  o.top = top;
  o.box_min = o.box_max = o.corners[0];
  for (const auto& c : o.corners) {
    o.box_min = o.box_min.cwiseMin(c);
    o.box_max = o.box_max.cwiseMax(c);
  }
  return o;
}

// Ray p + t*d (t >= 0) against segment a-b; t of the crossing, or +inf.
double RaySegment(const Eigen::Vector2d& p, const Eigen::Vector2d& d, const Eigen::Vector2d& a,
                  const Eigen::Vector2d& b) {
  const Eigen::Vector2d e = b - a;
  const double denom = d.x() * e.y() - d.y() * e.x();
  if (std::abs(denom) < 1e-15) return std::numeric_limits<double>::infinity();
  const Eigen::Vector2d ap = a - p;
  const double t = (ap.x() * e.y() - ap.y() * e.x()) / denom;
  const double s = (ap.x() * d.y() - ap.y() * d.x()) / denom;
  if (t < 0 || s < 0 || s > 1) return std::numeric_limits<double>::infinity();
  return t;
}

bool Inside(const Obstacle& o, const Eigen::Vector2d& p) {
  for (int i = 0; i < 4; ++i) {
    const Eigen::Vector2d e = o.corners[(i + 1) % 4] - o.corners[i];
    const Eigen::Vector2d q = p - o.corners[i];
    if (e.x() * q.y() - e.y() * q.x() < 0) return false;
  }
  return true;
}

bool SeenBy(const Obstacle& o, double laser_height) { return !o.top || *o.top > laser_height; }

}  // namespace

World::World(const Scenario& scenario) {
  for (const Wall& wall : scenario.walls) {
    const size_t n = wall.points.size();
    const size_t segments = wall.closed ? n : n - 1;
    for (size_t i = 0; i < segments; ++i) {
      const Eigen::Vector2d a = wall.points[i], b = wall.points[(i + 1) % n];
      if ((b - a).norm() < 1e-9) continue;
      if (wall.laser_visible)
        obstacles_.push_back(MakeRectangle((a + b) / 2, b - a, (b - a).norm() / 2 + wall.thickness / 2,
                                           wall.thickness / 2, wall.height));
      if (wall.acoustic != AcousticKind::kTransparent) {
        const Eigen::Vector2d u = (b - a).normalized();
        acoustic_walls_.push_back({a, b, Eigen::Vector2d(-u.y(), u.x()), wall.thickness / 2, wall.height,
                                   std::sqrt(1.0 - wall.absorption)});
      }
    }
  }
  for (const Source& s : scenario.sources) {
    if (!s.body) continue;
    const Eigen::Vector2d axis(std::cos(s.orientation), std::sin(s.orientation));
    // d along the axis, w across it.
    obstacles_.push_back(MakeRectangle(s.position, axis, s.body->y() / 2, s.body->x() / 2, std::nullopt));
  }
  BuildPriorMap(scenario);
}

double World::CastLaser(const Eigen::Vector2d& from, double angle, double max_range, double laser_height) const {
  const Eigen::Vector2d d(std::cos(angle), std::sin(angle));
  const Eigen::Vector2d end = from + max_range * d;
  const Eigen::Vector2d lo = from.cwiseMin(end), hi = from.cwiseMax(end);
  double best = std::numeric_limits<double>::infinity();
  for (const Obstacle& o : obstacles_) {
    if (!SeenBy(o, laser_height)) continue;
    if ((o.box_max.array() < lo.array()).any() || (o.box_min.array() > hi.array()).any()) continue;
    for (int i = 0; i < 4; ++i) best = std::min(best, RaySegment(from, d, o.corners[i], o.corners[(i + 1) % 4]));
  }
  return best <= max_range ? best : std::numeric_limits<double>::infinity();
}

void World::BuildPriorMap(const Scenario& scenario) {
  const double res = scenario.resolution;
  const Eigen::Vector2d size = scenario.bounds_max - scenario.bounds_min;
  const int width = static_cast<int>(std::ceil(size.x() / res - 1e-9));
  const int height = static_cast<int>(std::ceil(size.y() / res - 1e-9));
  double lowest_laser = std::numeric_limits<double>::infinity();
  for (const sensor::LaserMounting& l : scenario.robot.lasers) lowest_laser = std::min(lowest_laser, l.height);
  if (scenario.robot.lasers.empty()) lowest_laser = 0.0;

  OccupancyGrid solid(width, height, res, scenario.bounds_min, Cell::kFree);
  for (const Obstacle& o : obstacles_) {
    if (!SeenBy(o, lowest_laser)) continue;
    // A cell is occupied when its centre lies in the obstacle; an obstacle
    // thinner than a cell is first widened to one cell, so it has no gaps.
    const CellIndex lo = solid.WorldToCell(o.box_min.array() - res);
    const CellIndex hi = solid.WorldToCell(o.box_max.array() + res);
    Obstacle grown = o;
    const Eigen::Vector2d centre = (o.corners[0] + o.corners[2]) / 2;
    const Eigen::Vector2d u = (o.corners[1] - o.corners[0]).normalized();
    const Eigen::Vector2d v(-u.y(), u.x());
    const double half_u = (o.corners[1] - o.corners[0]).norm() / 2, half_v = (o.corners[3] - o.corners[0]).norm() / 2;
    const double min_half = res / 2 + 1e-9;
    const double grown_u = std::max(half_u, min_half), grown_v = std::max(half_v, min_half);
    grown.corners = {centre - grown_u * u - grown_v * v, centre + grown_u * u - grown_v * v,
                     centre + grown_u * u + grown_v * v, centre - grown_u * u + grown_v * v};
    for (int y = std::max(lo.y, 0); y <= std::min(hi.y, height - 1); ++y)
      for (int x = std::max(lo.x, 0); x <= std::min(hi.x, width - 1); ++x)
        if (Inside(grown, solid.CellCenter({x, y}))) solid.set({x, y}, Cell::kOccupied);
  }

  // Flood the free space the robot can reach; what borders it is what the
  // lasers can see.
  prior_map_ = OccupancyGrid(width, height, res, scenario.bounds_min, Cell::kUnknown);
  std::queue<CellIndex> frontier;
  std::vector<Eigen::Vector2d> seeds = scenario.robot.path;
  seeds.push_back(scenario.robot.start.translation());
  for (const auto& p : seeds) {
    const CellIndex c = solid.WorldToCell(p);
    if (solid.Contains(c) && solid.at(c) == Cell::kFree && prior_map_.at(c) == Cell::kUnknown) {
      prior_map_.set(c, Cell::kFree);
      frontier.push(c);
    }
  }
  while (!frontier.empty()) {
    const CellIndex c = frontier.front();
    frontier.pop();
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const CellIndex n{c.x + dx, c.y + dy};
        if (!solid.Contains(n) || prior_map_.at(n) != Cell::kUnknown) continue;
        if (solid.at(n) == Cell::kOccupied) {
          prior_map_.set(n, Cell::kOccupied);
        } else if (dx == 0 || dy == 0) {  // free space floods 4-connected
          prior_map_.set(n, Cell::kFree);
          frontier.push(n);
        }
      }
  }
}

}  // namespace sonomap::sim
