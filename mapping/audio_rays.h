#pragma once
// Audio rays (paper 2, three-layered selective audio ray tracing, Sect.
// II-A): what the ray-tracing and triangulation engines share. Pure: no
// I/O, no threads, no clock.
//
// A frame's rays are the prominent peaks of one of its scans (the site's
// `method`, MUSIC by default), each cast from the robot's centre at world
// azimuth ψ_w = ψ_r + θ. A peak is a ray when it is a local maximum
// standing `prominence_db` above the lower minimum within 45° on either
// side (scan_peaks.h) and `threshold_db` above the scan's median: T_l, or
// T_h when the robot is near large obstacles (more than `crowded_share` of
// the prior map's cells within `crowded_radius_m` are occupied), where the
// paper saw reverberation raise the whole spectrum; or, when lower,
// `floor_sigmas` standard deviations of the scan's own floor. At most
// `max_rays` per frame, the strongest.
//
// The cone of a ray, G(f), is traced on the site's prior map: sub-rays a
// cell apart at r_max across ψ_w ± δψ, each ending at its first occupied
// cell within r_max (a choice the paper leaves open: the occupied cells
// the robot can see, not those behind a wall).

#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "common/json_reader.h"
#include "common/occupancy_grid.h"
#include "common/status.h"
#include "sensor/frame.h"
#include "mapping/cell_key.h"
#include "mapping/mapping_engine.h"
#include "mapping/scan_peaks.h"

namespace sonomap::mapping {

// Why a ray was rejected (paper 2, Sect. II-B), or that it was not.
enum class RayRejection : uint8_t {
  kAccepted = 0,
  kWallOcclusion = 1,   // layer 1, CASE 1: no connected set covers ε1 of the cone
  kNearWall = 2,        // layer 1, CASE 2: the cone's cells spread more than ε2
  kReflection = 3,      // layer 1, CASE 3: the cone is mostly a reflection of a louder ray
  kOffWallSource = 4,   // layer 2: it points at an off-wall source found by triangulation
  kOccludedSource = 5,  // layer 3: a detected source lies behind its hit point
};
constexpr int kRayRejections = 6;
// "accepted", "wall_occlusion", "near_wall", "reflection", "off_wall_source", "occluded_source".
const char* RejectionName(RayRejection rejection);
// The layer that rejects it (1, 2, 3), 0 for accepted.
int RejectionLayer(RayRejection rejection);

struct AudioRay {
  int64_t session_id = 0;
  uint64_t seq = 0;            // the frame's
  float x = 0, y = 0;          // the robot's centre, world metres
  float azimuth = 0;           // ψ_w, world radians
  float strength_db = 0;       // the peak over the scan's median
  // Along ψ_w: the range to the first occupied cell within r_max (p_Γ),
  // metres; infinity when there is none.
  float hit_range = std::numeric_limits<float>::infinity();
  RayRejection rejection = RayRejection::kAccepted;

  Eigen::Vector2d origin() const { return {x, y}; }
  Eigen::Vector2d Direction() const;
  static constexpr size_t kBytes = 8 + 8 + 4 * 5 + 1;
  void AppendBytes(std::string& out) const;
  static AudioRay FromBytes(const char* p);
};

// How a frame's scan becomes rays.
struct RayPicking {
  sensor::DoaMethod method = sensor::DoaMethod::kMusic;
  double prominence_db = 1.0;
  // T_l and T_h over the scan's median (paper 2 gives no values): fixed
  // levels, right where MUSIC's peaks stand 10 dB and more over the median
  // (a small array in a dry room), too high where a large array's or a
  // reverberant room's stand 2-4 dB; there floor_sigmas below sets the
  // threshold from the scan itself.
  double threshold_low_db = 3.0;
  double threshold_high_db = 6.0;
  double crowded_radius_m = 1.0;
  double crowded_share = 0.15;
  int max_rays = 5;
  // Relative to the scan's own diffuse floor: a peak also stands out when
  // it clears `floor_sigmas` standard deviations of the scan's levels about
  // their median (σ = 1.4826 × the median absolute deviation in dB, which
  // the peaks barely move), when that is lower than T_l or T_h. A 3σ rule,
  // as a detector sets its threshold from the noise it measures: in a
  // reverberant room or with a large array the scan is flat, its scatter a
  // few tenths of a dB, and a weak source's peak stands 1.5-2 dB over the
  // median, under any fixed T_l; in an anechoic scan with deep sidelobes
  // the scatter is large and T_l holds. 0: T_l and T_h alone (the paper).
  double floor_sigmas = 3.0;

  // Reads the keys below from `o` (the engine's object at `path`), keeping
  // the defaults for absent ones.
  void Read(JsonReader& reader, const boost::json::object* o, const std::string& path);
  Status Validate(const std::string& path) const;
  static constexpr std::initializer_list<const char*> kKeys = {
      "method", "prominence_db", "threshold_low_db", "threshold_high_db", "crowded_radius_m", "crowded_share",
      "max_rays", "floor_sigmas"};
};

// An engine's rays, in the order they were cast, stored in record blocks of
// 64 (cell_key.h's RecordKey(block)).
class RayLog {
 public:
  static constexpr size_t kBlock = 64;
  const std::vector<AudioRay>& rays() const { return rays_; }
  AudioRay& at(size_t index) { return rays_[index]; }
  // Appends a ray; touches its block.
  void Append(const AudioRay& ray, ChangeSet& changed);
  // After changing rays_[index] in place.
  void Touched(size_t index, ChangeSet& changed) const;
  std::string BlockBytes(CellKey key) const;
  Status LoadBlock(CellKey key, std::string_view bytes);
  // The rays (of one session, or all) as REST and the viewer take them.
  std::vector<MapRay> ToMapRays(std::optional<int64_t> session_id) const;
  // What became of the rays, for people: "92 rays, all rejected (near wall
  // 41, wall occlusion 51)", "92 rays, 12 accepted, 80 rejected (...)", or
  // "no rays cast (no scan had a peak over the threshold)".
  std::string Summary() const;

 private:
  std::vector<AudioRay> rays_;
};

// An engine's parameter object may hold only these keys; the error lists them.
Status RefuseUnknownKeys(const boost::json::object& o, const std::string& engine, const std::vector<const char*>& keys);

// A cell of a cone: the first occupied cell of one or more sub-rays.
struct ConeCell {
  CellKey key;
  Eigen::Vector2d centre;
  int subrays = 0;  // the sub-rays that end in it (contiguous or not: counted)
};

struct Cone {
  int subray_count = 0;
  double subray_step = 0;              // radians
  std::vector<ConeCell> cells;         // distinct, in order of first sub-ray
  std::vector<int> cell_of_subray;     // per sub-ray: index into cells, -1 for none
  std::vector<double> subray_range;    // per sub-ray: entry range (inf for none)
};

// Traces rays on one site's prior map, keeping its scratch buffers.
class RayTracer {
 public:
  explicit RayTracer(const OccupancyGrid* grid);

  const OccupancyGrid& grid() const { return *grid_; }
  CellKey KeyOf(const Eigen::Vector2d& world) const;
  Eigen::Vector2d CellCentre(CellKey key) const;
  bool Occupied(CellKey key) const;

  // The frame's rays, strongest first, with hit ranges along r_max; empty
  // when the frame has no scan of the method (then `missing` says what it
  // lacks).
  void PickRays(const sensor::Frame& frame, int64_t session_id, const RayPicking& picking, double r_max_m,
                std::vector<AudioRay>& rays, std::string* missing);
  // G(f) of a ray: the cone ψ_w ± half_width within r_max.
  void TraceCone(const Eigen::Vector2d& from, double azimuth, double half_width, double r_max_m, Cone& cone) const;
  // The first occupied cell's entry range along one ray within max_range (inf: none).
  double HitRange(const Eigen::Vector2d& from, double azimuth, double max_range) const;
  // Whether the cells along the segment between two cells' centres are all
  // occupied (each sample's cell or one of its 8-neighbours): one surface.
  bool OccupiedBetween(CellKey a, CellKey b) const;
  // The distance from a world point to the nearest occupied cell's centre,
  // metres (a distance transform of the prior map, made on first use);
  // infinity on a map without occupied cells.
  double DistanceToOccupied(const Eigen::Vector2d& world) const;
  // The unit normal of the surface at an occupied cell, from the occupied
  // cells around it (least squares), pointing towards `towards`; none when
  // the cells around show no line.
  std::optional<Eigen::Vector2d> SurfaceNormal(CellKey key, const Eigen::Vector2d& towards) const;

 private:
  bool Crowded(const Eigen::Vector2d& at, const RayPicking& picking);

  const OccupancyGrid* grid_;
  ScanPeakFinder peaks_;
  std::vector<float> median_scratch_;
  std::vector<CellKey> disc_;  // the cells within crowded_radius_m, as offsets
  double disc_radius_m_ = -1;
  mutable std::vector<float> distance_;  // cells to the nearest occupied one, metres; empty until used
};

}  // namespace sonomap::mapping
