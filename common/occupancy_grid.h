#pragma once
// A 2-D occupancy grid in the world frame, with a fast ray cast.
//
// Cell (x, y) covers world [origin.x + x*res, origin.x + (x+1)*res) by
// [origin.y + y*res, ...): column x along world +x, row y along world +y, row
// 0 at the minimum y (the PGM image on disk is flipped; see map_io.h). Cells
// are stored row-major in one flat vector, values as in ROS nav_msgs:
// 0 free, 100 occupied, 255 (-1 as int8) unknown.

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <vector>

namespace sonomap {

enum class Cell : uint8_t { kFree = 0, kOccupied = 100, kUnknown = 255 };

struct CellIndex {
  int x = 0;  // column
  int y = 0;  // row
  bool operator==(const CellIndex&) const = default;
};

struct RayHit {
  CellIndex cell;
  double range = 0.0;  // metres from the ray's origin to where it enters `cell`
};

class OccupancyGrid {
 public:
  OccupancyGrid() = default;
  // origin: world position of the minimum corner of cell (0, 0), metres.
  OccupancyGrid(int width, int height, double resolution, Eigen::Vector2d origin,
                Cell fill = Cell::kUnknown);

  int width() const { return width_; }
  int height() const { return height_; }
  double resolution() const { return resolution_; }
  const Eigen::Vector2d& origin() const { return origin_; }
  const std::vector<Cell>& cells() const { return cells_; }

  bool Contains(CellIndex c) const { return c.x >= 0 && c.y >= 0 && c.x < width_ && c.y < height_; }
  Cell at(CellIndex c) const { return cells_[Offset(c)]; }
  void set(CellIndex c, Cell value) { cells_[Offset(c)] = value; }
  bool IsOccupied(CellIndex c) const { return Contains(c) && at(c) == Cell::kOccupied; }

  // The cell that contains world point p (may lie outside the grid).
  CellIndex WorldToCell(const Eigen::Vector2d& p) const;
  Eigen::Vector2d CellCenter(CellIndex c) const;

  // Walks the cells along the ray from `from` (world, metres) at world angle
  // `angle` (radians) with a DDA (Amanatides & Woo, 1987), and returns the
  // first occupied cell within max_range and the range at which the ray
  // enters it. A ray that starts in an occupied cell hits it at range 0.
  // Unknown cells let the ray through unless unknown_blocks. A ray that
  // starts outside the grid, or leaves it, finds nothing.
  std::optional<RayHit> CastRay(const Eigen::Vector2d& from, double angle, double max_range,
                                bool unknown_blocks = false) const;

  bool operator==(const OccupancyGrid& other) const = default;

 private:
  size_t Offset(CellIndex c) const {
    return static_cast<size_t>(c.y) * static_cast<size_t>(width_) + static_cast<size_t>(c.x);
  }

  int width_ = 0;
  int height_ = 0;
  double resolution_ = 0.05;
  Eigen::Vector2d origin_ = Eigen::Vector2d::Zero();
  std::vector<Cell> cells_;
};

// How much of `map`'s walls `other` has too: the fraction of `map`'s
// occupied cells (a sample of at most `max_samples`, evenly strided) that
// lie within `tolerance_m` of an occupied cell of `other`, both in the
// world frame. With `within`, only the cells that are known (free or
// occupied) in `within` count. 1 when no cell counts.
double OccupiedAgreement(const OccupancyGrid& map, const OccupancyGrid& other, double tolerance_m,
                         const OccupancyGrid* within = nullptr, size_t max_samples = 20000);

}  // namespace sonomap
