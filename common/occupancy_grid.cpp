#include "common/occupancy_grid.h"

#include <algorithm>

#include <cassert>
#include <cmath>
#include <limits>

namespace sonomap {

OccupancyGrid::OccupancyGrid(int width, int height, double resolution, Eigen::Vector2d origin,
                             Cell fill)
    : width_(width),
      height_(height),
      resolution_(resolution),
      origin_(origin),
      cells_(static_cast<size_t>(width) * static_cast<size_t>(height), fill) {
  assert(width >= 0 && height >= 0 && resolution > 0);
}

CellIndex OccupancyGrid::WorldToCell(const Eigen::Vector2d& p) const {
  const Eigen::Vector2d u = (p - origin_) / resolution_;
  return {static_cast<int>(std::floor(u.x())), static_cast<int>(std::floor(u.y()))};
}

Eigen::Vector2d OccupancyGrid::CellCenter(CellIndex c) const {
  return origin_ + resolution_ * Eigen::Vector2d(c.x + 0.5, c.y + 0.5);
}

std::optional<RayHit> OccupancyGrid::CastRay(const Eigen::Vector2d& from, double angle,
                                             double max_range, bool unknown_blocks) const {
  CellIndex cell = WorldToCell(from);
  if (!Contains(cell)) return std::nullopt;
  const auto blocks = [&](CellIndex c) {
    const Cell v = at(c);
    return v == Cell::kOccupied || (unknown_blocks && v == Cell::kUnknown);
  };
  if (blocks(cell)) return RayHit{cell, 0.0};

  // All in cell units: t is the distance along the ray / resolution.
  const Eigen::Vector2d u = (from - origin_) / resolution_;
  const double dx = std::cos(angle), dy = std::sin(angle);
  constexpr double kInf = std::numeric_limits<double>::infinity();
  const int step_x = dx > 0 ? 1 : -1;
  const int step_y = dy > 0 ? 1 : -1;
  const double t_delta_x = dx != 0 ? std::abs(1.0 / dx) : kInf;
  const double t_delta_y = dy != 0 ? std::abs(1.0 / dy) : kInf;
  double t_max_x = dx != 0 ? ((dx > 0 ? cell.x + 1 - u.x() : u.x() - cell.x) * t_delta_x) : kInf;
  double t_max_y = dy != 0 ? ((dy > 0 ? cell.y + 1 - u.y() : u.y() - cell.y) * t_delta_y) : kInf;
  const double t_limit = max_range / resolution_;

  while (true) {
    double t_entry;
    if (t_max_x < t_max_y) {
      t_entry = t_max_x;
      cell.x += step_x;
      t_max_x += t_delta_x;
    } else {
      t_entry = t_max_y;
      cell.y += step_y;
      t_max_y += t_delta_y;
    }
    if (t_entry > t_limit || !Contains(cell)) return std::nullopt;
    if (blocks(cell)) return RayHit{cell, t_entry * resolution_};
  }
}

double OccupiedAgreement(const OccupancyGrid& map, const OccupancyGrid& other, double tolerance_m,
                         const OccupancyGrid* within, size_t max_samples) {
  size_t occupied = 0;
  for (const Cell c : map.cells()) occupied += c == Cell::kOccupied;
  if (occupied == 0) return 1.0;
  const size_t stride = std::max<size_t>(1, occupied / std::max<size_t>(max_samples, 1));
  const int reach = static_cast<int>(std::ceil(tolerance_m / other.resolution()));
  size_t seen = 0, sampled = 0, agreed = 0;
  for (int y = 0; y < map.height(); ++y)
    for (int x = 0; x < map.width(); ++x) {
      if (map.at({x, y}) != Cell::kOccupied || seen++ % stride != 0) continue;
      const Eigen::Vector2d p = map.CellCenter({x, y});
      if (within) {
        const CellIndex w = within->WorldToCell(p);
        if (!within->Contains(w) || within->at(w) == Cell::kUnknown) continue;
      }
      ++sampled;
      const CellIndex centre = other.WorldToCell(p);
      bool near = false;
      for (int dy = -reach; dy <= reach && !near; ++dy)
        for (int dx = -reach; dx <= reach && !near; ++dx) {
          const CellIndex c{centre.x + dx, centre.y + dy};
          near = other.IsOccupied(c) && (other.CellCenter(c) - p).norm() <= tolerance_m + other.resolution() / 2;
        }
      agreed += near;
    }
  return sampled ? static_cast<double>(agreed) / static_cast<double>(sampled) : 1.0;
}

}  // namespace sonomap
