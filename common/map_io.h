#pragma once
// Occupancy grids on disk in the ROS map_server format: a YAML file with
// `image`, `resolution`, `origin: [x, y, yaw]`, `negate`, `occupied_thresh`,
// `free_thresh` and optionally `mode` (trinary | scale | raw), beside an
// 8-bit image (PGM as written here; any format OpenCV reads on load), top row
// = maximum y.
//
// Saving writes trinary values (occupied 0, free 254, unknown 205, as ROS's
// map_saver does), so a saved and loaded map is the same map cell for cell.

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "common/occupancy_grid.h"
#include "common/status.h"

namespace sonomap {

// OpenCV prints its own warnings to stderr (e.g. "[ WARN:0@0.2] ... imwrite_"),
// inside our one-line errors: every program that draws or reads images
// calls this once at start-up, and our callers report the failure instead.
void SilenceOpenCvLogging();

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
  MapMarker() = default;
  MapMarker(std::string label_text, Eigen::Vector2d at) : label(std::move(label_text)), position(at) {}
  std::string label;
  Eigen::Vector2d position;  // world frame, metres
  // Optional directivity rose: one petal per sector (world radians), its
  // length following the level (dB) from `rose_floor_db` to `rose_top_db`;
  // a petal without a level (never observed) is drawn as a grey outline.
  struct Petal {
    double from = 0, to = 0;
    std::optional<double> level_db;
  };
  std::vector<Petal> rose;
  double rose_floor_db = 0, rose_top_db = 0;
  std::optional<double> direction;  // world radians: an arrow
};
Status SaveMapPng(const OccupancyGrid& grid, const std::string& png_path,
                  const std::vector<Eigen::Vector2d>& trajectory = {}, const std::vector<MapMarker>& sources = {});

// A value layer over the grid's cells (row-major, y up, width × height; NaN
// where there is none), drawn as a colour map over the grid with a colour
// bar in `unit` from `low` to `high` (values outside are clamped).
struct MapLayer {
  std::vector<float> values;
  double low = 0, high = 1;
  std::string unit;  // under the colour bar, a line per ", "-separated part
  std::string note;  // when not empty, a line under the title (why the map shows little)
};
// A line to draw over the map (an audio ray), in a colour (8-bit RGB).
struct MapSegment {
  Eigen::Vector2d from, to;  // world frame, metres
  std::array<uint8_t, 3> rgb{0, 0, 0};
};
// The PNG bytes of the map with an optional layer, segments (under the
// markers), markers and a title; `legend` lines (text, colour) go under
// the colour bar.
Result<std::string> RenderMapPng(const OccupancyGrid& grid, const std::string& title, const MapLayer* layer,
                                 const std::vector<Eigen::Vector2d>& trajectory, const std::vector<MapMarker>& sources,
                                 const std::vector<MapSegment>& segments = {},
                                 const std::vector<std::pair<std::string, std::array<uint8_t, 3>>>& legend = {});

// The ROS map_server pair in memory: the 8-bit PGM (P5; trinary: occupied 0,
// free 254, unknown 205; top row = maximum y) and its YAML naming `image_name`.
std::string EncodeMapPgm(const OccupancyGrid& grid);
std::string MapYaml(const OccupancyGrid& grid, const std::string& image_name);

}  // namespace sonomap
