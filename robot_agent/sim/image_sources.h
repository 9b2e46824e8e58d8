#pragma once
// Image-source model (Allen & Berkley 1979; Borish 1984 for arbitrary
// polygons) for vertical wall segments plus an optional floor and ceiling.
//
// The images depend only on the sources and the walls, so they are built once.
// Whether an image's path reaches a receiver is checked per receiver position
// by backtracking: every reflection point must lie on the wall's face, every
// leg must be unobstructed by other walls (a low wall blocks only where the
// leg passes below its top), and a reflection off a low wall counts only
// below its top. The floor and ceiling reflections are the vertical image
// series; they commute with the vertical walls, so a 3-D image is a 2-D wall
// image at the height of a floor/ceiling image.

#include <Eigen/Core>
#include <vector>

#include "robot_agent/sim/scenario.h"
#include "robot_agent/sim/world.h"

namespace sonomap::sim {

struct ImageSource {
  int source = 0;                   // index into Scenario::sources
  Eigen::Vector2d image;            // horizontal position of the image
  double z = 0;                     // height of the image (floor/ceiling series)
  std::vector<int> walls;           // reflection order from the source: walls[0] first
  std::vector<int> sides;           // the face (+1 / -1 along the wall normal) each reflection uses
  double reflection_gain = 1;       // product of pressure reflection coefficients
  int order() const { return static_cast<int>(walls.size()) + z_order; }
  int z_order = 0;
};

class ImageSourceModel {
 public:
  ImageSourceModel(const Scenario& scenario, const World& world);

  // How many images the model of `scenario` with `wall_count` wall
  // segments can hold: per source, W (W - 1)^(k - 1) wall images of order
  // k, each with the floor/ceiling series up to the remaining order. An
  // upper bound (images inside a wall are skipped), computed without
  // building anything, so that a world too complex to simulate is refused
  // before memory runs out: the count grows as W^order.
  static double CountUpperBound(const Scenario& scenario, size_t wall_count);

  const std::vector<ImageSource>& images() const { return images_; }

  // The path gain of `image` at a receiver at `receiver` (horizontal) and
  // height `receiver_z`: reflection coefficients times the source's
  // directivity toward the path's first leg; 0 when the path is not valid
  // there. Spreading and delay are the caller's (from the image's distance).
  double PathGain(const ImageSource& image, const Eigen::Vector2d& receiver, double receiver_z) const;

  // The longest path any image can have to a point inside the world's
  // bounds, metres (sizes the delay lines).
  double max_path_length() const { return max_path_length_; }

 private:
  double FoldHeight(double z) const;
  bool LegClear(const Eigen::Vector2d& from, const Eigen::Vector2d& to, int skip_a, int skip_b,
                double s_from, double total, double z_receiver, double z_image) const;

  const Scenario& scenario_;
  const std::vector<AcousticWall>& walls_;
  std::vector<ImageSource> images_;
  double max_path_length_ = 0;
};

}  // namespace sonomap::sim
