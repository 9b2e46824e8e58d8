#include "wire/map_conversions.h"

#include <cmath>
#include <string>

namespace sonomap {

v1::Pose2 ToProto(const Pose2& pose) {
  v1::Pose2 p;
  p.set_x(pose.x);
  p.set_y(pose.y);
  p.set_theta(pose.theta);
  return p;
}

Pose2 FromProto(const v1::Pose2& proto) { return {proto.x(), proto.y(), proto.theta()}; }

v1::OccupancyGridMap ToProto(const OccupancyGrid& grid) {
  v1::OccupancyGridMap m;
  m.set_resolution(grid.resolution());
  *m.mutable_origin() = ToProto(Pose2{grid.origin().x(), grid.origin().y(), 0.0});
  m.set_width(static_cast<uint32_t>(grid.width()));
  m.set_height(static_cast<uint32_t>(grid.height()));
  m.set_cells(reinterpret_cast<const char*>(grid.cells().data()), grid.cells().size());
  return m;
}

Status ValidateGridProto(const v1::OccupancyGridMap& proto) {
  if (!(proto.resolution() >= 0.001 && proto.resolution() <= 100))
    return Status::Error("prior_map.resolution: expected a cell size in [0.001, 100] m, got " +
                         NumberText(proto.resolution()));
  const auto& o = proto.origin();
  if (!std::isfinite(o.x()) || !std::isfinite(o.y()) || o.theta() != 0.0)
    return Status::Error("prior_map.origin: expected finite x, y and theta 0, got [" + NumberText(o.x()) + ", " +
                         NumberText(o.y()) + ", " + NumberText(o.theta()) + "]");
  if (std::abs(o.x()) > 1e7 || std::abs(o.y()) > 1e7)
    return Status::Error("prior_map.origin: expected coordinates within 1e7 m");
  constexpr uint64_t kMaxCells = 1ull << 28;  // 256 M cells: 13 km square at 5 cm
  if (proto.width() == 0 || proto.height() == 0)
    return Status::Error("prior_map: expected at least one cell, got " + std::to_string(proto.width()) + " x " +
                         std::to_string(proto.height()));
  const uint64_t n = uint64_t{proto.width()} * proto.height();
  if (n > kMaxCells || proto.width() > (1u << 30) || proto.height() > (1u << 30))
    return Status::Error("prior_map: " + std::to_string(proto.width()) + " x " + std::to_string(proto.height()) +
                         " cells; at most " + std::to_string(kMaxCells));
  if (proto.cells().size() != n)
    return Status::Error("prior_map.cells: expected width*height = " + std::to_string(n) +
                         " bytes, got " + std::to_string(proto.cells().size()));
  const auto* bytes = reinterpret_cast<const uint8_t*>(proto.cells().data());
  for (uint64_t i = 0; i < n; ++i)
    if (bytes[i] != 0 && bytes[i] != 100 && bytes[i] != 255)
      return Status::Error("prior_map.cells[" + std::to_string(i) + "]: expected 0, 100 or 255, got " +
                           std::to_string(bytes[i]));
  return OkStatus();
}

Result<OccupancyGrid> FromProto(const v1::OccupancyGridMap& proto) {
  SONOMAP_RETURN_IF_ERROR(ValidateGridProto(proto));
  const auto& o = proto.origin();
  const uint64_t n = uint64_t{proto.width()} * proto.height();
  OccupancyGrid grid(static_cast<int>(proto.width()), static_cast<int>(proto.height()),
                     proto.resolution(), {o.x(), o.y()});
  const auto* bytes = reinterpret_cast<const uint8_t*>(proto.cells().data());
  for (uint64_t i = 0; i < n; ++i) {
    const uint8_t v = bytes[i];
    grid.set({static_cast<int>(i % proto.width()), static_cast<int>(i / proto.width())},
             static_cast<Cell>(v));
  }
  return grid;
}

}  // namespace sonomap
