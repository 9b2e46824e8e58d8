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
  BuildObstacleIndex();
  BuildPriorMap(scenario);
}

void World::BuildObstacleIndex() {
  if (obstacles_.empty()) return;
  Eigen::Vector2d lo = obstacles_[0].box_min, hi = obstacles_[0].box_max;
  for (const Obstacle& o : obstacles_) {
    lo = lo.cwiseMin(o.box_min);
    hi = hi.cwiseMax(o.box_max);
  }
  // At most 2^16 cells (a few per obstacle in a detailed plan), none under 10 cm.
  const Eigen::Vector2d size = (hi - lo).cwiseMax(1e-6);
  index_cell_m_ = std::max(0.1, std::sqrt(size.x() * size.y() / 65536.0));
  index_nx_ = std::clamp(static_cast<int>(std::ceil(size.x() / index_cell_m_)), 1, 4096);
  index_ny_ = std::clamp(static_cast<int>(std::ceil(size.y() / index_cell_m_)), 1, 4096);
  index_cell_m_ = std::max(size.x() / index_nx_, size.y() / index_ny_) * (1 + 1e-9);
  index_origin_ = lo;
  index_cells_.assign(static_cast<size_t>(index_nx_) * static_cast<size_t>(index_ny_), {});
  for (size_t i = 0; i < obstacles_.size(); ++i) {
    const Obstacle& o = obstacles_[i];
    for (int y = IndexCell(o.box_min, 1); y <= IndexCell(o.box_max, 1); ++y)
      for (int x = IndexCell(o.box_min, 0); x <= IndexCell(o.box_max, 0); ++x)
        index_cells_[static_cast<size_t>(y) * static_cast<size_t>(index_nx_) + static_cast<size_t>(x)].push_back(
            static_cast<uint32_t>(i));
  }
}

int World::IndexCell(const Eigen::Vector2d& p, int axis) const {
  const int n = axis == 0 ? index_nx_ : index_ny_;
  return std::clamp(static_cast<int>(std::floor((p[axis] - index_origin_[axis]) / index_cell_m_)), 0, n - 1);
}

double World::CastLaser(const Eigen::Vector2d& from, double angle, double max_range, double laser_height) const {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  if (index_cells_.empty()) return kInf;
  const Eigen::Vector2d d(std::cos(angle), std::sin(angle));
  // The part of the ray inside the index's box (slabs).
  const Eigen::Vector2d box_hi = index_origin_ + index_cell_m_ * Eigen::Vector2d(index_nx_, index_ny_);
  double t_in = 0, t_out = max_range;
  for (int k = 0; k < 2; ++k) {
    if (std::abs(d[k]) < 1e-15) {
      if (from[k] < index_origin_[k] || from[k] > box_hi[k]) return kInf;
      continue;
    }
    double t0 = (index_origin_[k] - from[k]) / d[k], t1 = (box_hi[k] - from[k]) / d[k];
    if (t0 > t1) std::swap(t0, t1);
    t_in = std::max(t_in, t0);
    t_out = std::min(t_out, t1);
  }
  if (t_in > t_out) return kInf;
  // Walk the cells in the ray's order (Amanatides & Woo): a hit at range t
  // lies in the cell the ray is in at t, so once every cell the ray enters
  // before the best hit has been tested, nothing nearer is left.
  const Eigen::Vector2d start = from + t_in * d;
  int cell[2], step[2];
  double t_next[2], t_delta[2];
  const int n[2] = {index_nx_, index_ny_};
  for (int k = 0; k < 2; ++k) {
    cell[k] = IndexCell(start, k);
    step[k] = d[k] > 0 ? 1 : -1;
    if (std::abs(d[k]) < 1e-15) {
      t_next[k] = t_delta[k] = kInf;
    } else {
      const double boundary = index_origin_[k] + index_cell_m_ * (cell[k] + (d[k] > 0 ? 1 : 0));
      t_next[k] = (boundary - from[k]) / d[k];
      t_delta[k] = index_cell_m_ / std::abs(d[k]);
    }
  }
  double best = kInf;
  while (true) {
    for (const uint32_t i : index_cells_[static_cast<size_t>(cell[1]) * static_cast<size_t>(index_nx_) +
                                         static_cast<size_t>(cell[0])]) {
      const Obstacle& o = obstacles_[i];
      if (!SeenBy(o, laser_height)) continue;
      for (int c = 0; c < 4; ++c) best = std::min(best, RaySegment(from, d, o.corners[c], o.corners[(c + 1) % 4]));
    }
    const int k = t_next[0] < t_next[1] ? 0 : 1;
    const double leave = t_next[k];
    if (best <= leave || leave > t_out) break;
    cell[k] += step[k];
    if (cell[k] < 0 || cell[k] >= n[k]) break;
    t_next[k] += t_delta[k];
  }
  return best <= max_range ? best : kInf;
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
