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
#include <vector>

#include "common/occupancy_grid.h"
#include "common/status.h"

namespace sonomap {

// Loads `yaml_path`; the image path is relative to the YAML's folder unless
// absolute. Errors name the file and the key.
Result<OccupancyGrid> LoadMap(const std::string& yaml_path);

// Writes `yaml_path` and, beside it, the image `<stem>.pgm`.
Status SaveMap(const OccupancyGrid& grid, const std::string& yaml_path);

// A map for people, as a PNG: walls black, free white, unknown grey, a
// scale bar, the world origin, and when given the robot's trajectory (blue)
// and labelled source positions (red). Small grids are scaled up to about
// 800 pixels; large ones are drawn one pixel per cell.
struct MapMarker {
  std::string label;
  Eigen::Vector2d position;  // world frame, metres
};
Status SaveMapPng(const OccupancyGrid& grid, const std::string& png_path,
                  const std::vector<Eigen::Vector2d>& trajectory = {}, const std::vector<MapMarker>& sources = {});

}  // namespace sonomap
