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

}  // namespace sonomap
