#include "common/proto_conversions.h"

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

Result<OccupancyGrid> FromProto(const v1::OccupancyGridMap& proto) {
  if (!(proto.resolution() > 0) || !std::isfinite(proto.resolution()))
    return Status::Error("prior_map.resolution: expected a positive number, got " +
                         std::to_string(proto.resolution()));
  const auto& o = proto.origin();
  if (!std::isfinite(o.x()) || !std::isfinite(o.y()) || o.theta() != 0.0)
    return Status::Error("prior_map.origin: expected finite x, y and theta 0");
  constexpr uint64_t kMaxCells = 1ull << 28;  // 256 M cells: 13 km square at 5 cm
  const uint64_t n = uint64_t{proto.width()} * proto.height();
  if (n > kMaxCells) return Status::Error("prior_map: " + std::to_string(n) + " cells is too large");
  if (proto.cells().size() != n)
    return Status::Error("prior_map.cells: expected width*height = " + std::to_string(n) +
                         " bytes, got " + std::to_string(proto.cells().size()));
  OccupancyGrid grid(static_cast<int>(proto.width()), static_cast<int>(proto.height()),
                     proto.resolution(), {o.x(), o.y()});
  const auto* bytes = reinterpret_cast<const uint8_t*>(proto.cells().data());
  for (uint64_t i = 0; i < n; ++i) {
    const uint8_t v = bytes[i];
    if (v != 0 && v != 100 && v != 255)
      return Status::Error("prior_map.cells[" + std::to_string(i) + "]: expected 0, 100 or 255, got " +
                           std::to_string(v));
    grid.set({static_cast<int>(i % proto.width()), static_cast<int>(i / proto.width())},
             static_cast<Cell>(v));
  }
  return grid;
}

}  // namespace sonomap
