#pragma once
// Free ToProto/FromProto functions beside the native types (Cartographer
// style). FromProto validates: a message from the wire is bad input.

#include "common/occupancy_grid.h"
#include "common/pose2.h"
#include "common/status.h"
#include "proto/sonomap/v1/geometry.pb.h"
#include "proto/sonomap/v1/map.pb.h"

namespace sonomap {

v1::Pose2 ToProto(const Pose2& pose);
Pose2 FromProto(const v1::Pose2& proto);

v1::OccupancyGridMap ToProto(const OccupancyGrid& grid);
// Checks the sizes, the resolution, the origin and every cell value.
Result<OccupancyGrid> FromProto(const v1::OccupancyGridMap& proto);
// The checks of FromProto without building the grid: a resolution in
// [0.001, 100] m, a finite origin with theta 0, 1 to 2^28 cells, exactly
// width * height cell bytes of 0, 100 or 255.
Status ValidateGridProto(const v1::OccupancyGridMap& proto);

}  // namespace sonomap
