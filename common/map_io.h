#pragma once
// Occupancy grids on disk in the ROS map_server format: a YAML file with
// `image`, `resolution`, `origin: [x, y, yaw]`, `negate`, `occupied_thresh`,
// `free_thresh` and optionally `mode` (trinary | scale | raw), beside an
// 8-bit image (PGM as written here; any format OpenCV reads on load), top row
// = maximum y.
//
// Saving writes trinary values (occupied 0, free 254, unknown 205, as ROS's
// map_saver does), so a saved and loaded map is the same map cell for cell.

#include <string>

#include "common/occupancy_grid.h"
#include "common/status.h"

namespace sonomap {

// Loads `yaml_path`; the image path is relative to the YAML's folder unless
// absolute. Errors name the file and the key.
Result<OccupancyGrid> LoadMap(const std::string& yaml_path);

// Writes `yaml_path` and, beside it, the image `<stem>.pgm`.
Status SaveMap(const OccupancyGrid& grid, const std::string& yaml_path);

}  // namespace sonomap
