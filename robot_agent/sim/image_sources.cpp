#include "robot_agent/sim/image_sources.h"

#include <algorithm>
#include <cmath>

namespace sonomap::sim {
namespace {

struct FaceHit {
  bool ok = false;
  Eigen::Vector2d point;
  double t = 0;  // fraction along the queried segment
};

// Where segment p->q crosses the face line of `wall` on `side`, if within the face.
FaceHit CrossFace(const AcousticWall& wall, int side, const Eigen::Vector2d& p, const Eigen::Vector2d& q) {
  const Eigen::Vector2d offset = side * wall.half_thickness * wall.normal;
  const Eigen::Vector2d a = wall.a + offset, e = wall.b - wall.a;
  const Eigen::Vector2d d = q - p;
  const double denom = d.x() * e.y() - d.y() * e.x();
  if (std::abs(denom) < 1e-12) return {};
  const Eigen::Vector2d ap = a - p;
  const double t = (ap.x() * e.y() - ap.y() * e.x()) / denom;
  const double s = (ap.x() * d.y() - ap.y() * d.x()) / denom;
  if (t < 0 || t > 1 || s < 0 || s > 1) return {};
  return {true, p + t * d, t};
}

// Fraction along p->q where it crosses the centre line of `wall`, or -1.
double CrossCentre(const AcousticWall& wall, const Eigen::Vector2d& p, const Eigen::Vector2d& q) {
  const Eigen::Vector2d e = wall.b - wall.a, d = q - p;
  const double denom = d.x() * e.y() - d.y() * e.x();
  if (std::abs(denom) < 1e-12) return -1;
  const Eigen::Vector2d ap = wall.a - p;
  const double t = (ap.x() * e.y() - ap.y() * e.x()) / denom;
  const double s = (ap.x() * d.y() - ap.y() * d.x()) / denom;
  if (t <= 1e-9 || t >= 1 - 1e-9 || s < 0 || s > 1) return -1;
  return t;
}

}  // namespace

double ImageSourceModel::CountUpperBound(const Scenario& scenario, size_t wall_count) {
  const int order = scenario.acoustics.reflection_order;
  const double w = static_cast<double>(wall_count);
  double total = 0, planar = 1;  // planar: wall images of order k per source
  for (int k = 0; k <= order; ++k) {
    if (k == 1) planar = w;
    if (k > 1) planar *= std::max(w - 1, 0.0);
    // Floor/ceiling images of order j: 1 at j = 0, then 2 of each order.
    const double z_images = scenario.acoustics.floor_ceiling ? 1.0 + 2.0 * (order - k) : 1.0;
    total += planar * z_images;
  }
  return total * static_cast<double>(scenario.sources.size());
}

ImageSourceModel::ImageSourceModel(const Scenario& scenario, const World& world)
    : scenario_(scenario), walls_(world.acoustic_walls()) {
  const int max_order = scenario.acoustics.reflection_order;
  const auto& fc = scenario.acoustics.floor_ceiling;

  // The vertical image series: heights and gains, up to max_order.
  struct ZImage {
    double z, gain;
    int order, last;  // last plane: 0 floor, 1 ceiling, -1 none
  };
  for (size_t si = 0; si < scenario.sources.size(); ++si) {
    const Source& src = scenario.sources[si];
    std::vector<ZImage> z_images = {{src.height, 1.0, 0, -1}};
    if (fc) {
      const double g_floor = std::sqrt(1 - fc->floor_absorption), g_ceil = std::sqrt(1 - fc->ceiling_absorption);
      for (size_t i = 0; i < z_images.size(); ++i) {
        const ZImage zi = z_images[i];
        if (zi.order >= max_order) continue;
        if (zi.last != 0) z_images.push_back({-zi.z, zi.gain * g_floor, zi.order + 1, 0});
        if (zi.last != 1) z_images.push_back({2 * fc->ceiling_height - zi.z, zi.gain * g_ceil, zi.order + 1, 1});
      }
    }
    // The horizontal images, breadth first.
    std::vector<ImageSource> planar = {{static_cast<int>(si), src.position, 0, {}, {}, 1.0, 0}};
    for (size_t i = 0; i < planar.size(); ++i) {
      const ImageSource base = planar[i];
      if (static_cast<int>(base.walls.size()) >= max_order) continue;
      for (int w = 0; w < static_cast<int>(walls_.size()); ++w) {
        if (!base.walls.empty() && base.walls.back() == w) continue;
        const AcousticWall& wall = walls_[w];
        const double dist = (base.image - wall.a).dot(wall.normal);
        if (std::abs(dist) <= wall.half_thickness) continue;  // inside the wall: no image
        const int side = dist > 0 ? 1 : -1;
        const double to_face = dist - side * wall.half_thickness;
        ImageSource img = base;
        img.image = base.image - 2 * to_face * wall.normal;
        img.walls.push_back(w);
        img.sides.push_back(side);
        img.reflection_gain *= wall.reflection_gain;
        planar.push_back(std::move(img));
      }
    }
    for (const ImageSource& p : planar)
      for (const ZImage& zi : z_images) {
        if (static_cast<int>(p.walls.size()) + zi.order > max_order) continue;
        ImageSource img = p;
        img.z = zi.z;
        img.z_order = zi.order;
        img.reflection_gain *= zi.gain;
        images_.push_back(std::move(img));
      }
  }

  const double ceiling = fc ? fc->ceiling_height : 3.0;
  for (const ImageSource& img : images_)
    for (const Eigen::Vector2d& corner : {scenario.bounds_min, scenario.bounds_max,
                                         Eigen::Vector2d(scenario.bounds_min.x(), scenario.bounds_max.y()),
                                         Eigen::Vector2d(scenario.bounds_max.x(), scenario.bounds_min.y())}) {
      const double dz = std::max(std::abs(img.z), std::abs(img.z - ceiling));
      max_path_length_ = std::max(max_path_length_, std::hypot((img.image - corner).norm(), dz));
    }
}

double ImageSourceModel::FoldHeight(double z) const {
  if (!scenario_.acoustics.floor_ceiling) return z;
  const double h = scenario_.acoustics.floor_ceiling->ceiling_height;
  double m = std::fmod(z, 2 * h);
  if (m < 0) m += 2 * h;
  return m > h ? 2 * h - m : m;
}

// `s_from` is the horizontal distance from the receiver, along the unfolded
// path, at which this leg starts; `total` is the unfolded horizontal length.
bool ImageSourceModel::LegClear(const Eigen::Vector2d& from, const Eigen::Vector2d& to, int skip_a,
                                int skip_b, double s_from, double total, double z_receiver,
                                double z_image) const {
  const double length = (to - from).norm();
  for (int w = 0; w < static_cast<int>(walls_.size()); ++w) {
    if (w == skip_a || w == skip_b) continue;
    const double t = CrossCentre(walls_[w], from, to);
    if (t < 0) continue;
    if (!walls_[w].top) return false;
    const double s = s_from + t * length;
    const double z = FoldHeight(z_receiver + (z_image - z_receiver) * (total > 0 ? s / total : 0));
    if (z < *walls_[w].top) return false;  // passes below the low wall's top
  }
  return true;
}

double ImageSourceModel::PathGain(const ImageSource& image, const Eigen::Vector2d& receiver,
                                  double receiver_z) const {
  const Source& src = scenario_.sources[image.source];
  const double total = (image.image - receiver).norm();
  // Backtrack from the receiver: the last reflection is nearest to it.
  Eigen::Vector2d point = receiver;
  double s = 0;
  int previous_wall = -1;
  // Images of the shorter reflection sequences, rebuilt on the way back.
  std::vector<Eigen::Vector2d> chain(image.walls.size() + 1);
  chain[0] = src.position;
  for (size_t k = 0; k < image.walls.size(); ++k) {
    const AcousticWall& wall = walls_[image.walls[k]];
    const double to_face = (chain[k] - wall.a).dot(wall.normal) - image.sides[k] * wall.half_thickness;
    chain[k + 1] = chain[k] - 2 * to_face * wall.normal;
  }
  for (size_t k = image.walls.size(); k-- > 0;) {
    const int w = image.walls[k];
    const AcousticWall& wall = walls_[w];
    // The receiver side of this reflection must be the face's side.
    if ((point - wall.a).dot(wall.normal) * image.sides[k] <= wall.half_thickness) return 0.0;
    const FaceHit hit = CrossFace(wall, image.sides[k], point, chain[k + 1]);
    if (!hit.ok) return 0.0;
    if (!LegClear(point, hit.point, previous_wall, w, s, total, receiver_z, image.z)) return 0.0;
    const double leg = (hit.point - point).norm();
    s += leg;
    if (wall.top) {
      const double z = FoldHeight(receiver_z + (image.z - receiver_z) * (total > 0 ? s / total : 0));
      if (z >= *wall.top) return 0.0;  // the path passes above the low wall: no reflection
    }
    point = hit.point;
    previous_wall = w;
  }
  if (!LegClear(point, src.position, previous_wall, -1, s, total, receiver_z, image.z)) return 0.0;
  const Eigen::Vector2d leaving = point - src.position;
  const double angle = std::atan2(leaving.y(), leaving.x()) - src.orientation;
  return image.reflection_gain * src.directivity.Gain(angle);
}

}  // namespace sonomap::sim
