#pragma once
// Finding sources in what the ray engines accumulate (paper 2): weighted
// k-means over a probability map's cells, and the triangulation of rays
// (pairwise intersections, then consensus clusters). Pure: no I/O.

#include <cstdint>
#include <deque>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "common/status.h"
#include "mapping/audio_rays.h"
#include "mapping/cell_key.h"

namespace sonomap::mapping {

struct WeightedPoint {
  Eigen::Vector2d position;
  double weight = 0;
};

struct PointCluster {
  Eigen::Vector2d centre;   // weighted mean of its members
  double weight = 0;        // sum of its members' weights
  double max_weight = 0;    // its heaviest member's
  size_t members = 0;
};

// Weighted k-means (Lloyd) with at most `max_clusters` clusters whose
// centres stay at least `min_distance_m` apart (paper 2's N_max and Δ_min).
// Deterministic: seeded with the heaviest point, then farthest-first
// (weight × squared distance to the nearest seed) among the points at least
// Δ_min from every seed; after convergence, clusters nearer than Δ_min are
// merged. Points in the order given decide ties. Heaviest cluster first.
std::vector<PointCluster> WeightedKMeans(const std::vector<WeightedPoint>& points, int max_clusters,
                                         double min_distance_m, int iterations = 25);

struct TriangulationParameters {
  double min_baseline_m = 0.5;     // the two robot positions at least this far apart
  double min_crossing_deg = 15;    // and the rays crossing at least this steeply
  double max_range_m = 6;          // the intersection within this of both robots
  // and at least this far from both: rays crossing at a robot's own place
  // say nothing (a source cannot stand where the robot drives), and there
  // gather the crossings of rays to two different sources.
  double min_range_m = 0.5;
  // A source nearer than this to where a ray was cast from stood in the
  // robot's way: the robot (some 0.4 m across) drove through it, so it is
  // rays crossing, not a source.
  double path_clearance_m = 0.25;
  int window_frames = 100;         // each ray meets the rays of the last 100 frames of its session (10 s),
  int pair_stride_frames = 4;      // of every 4th of them: neighbouring frames add little but cost
  int max_rays_considered = 6000;  // the RANSAC test takes at most this many rays, evenly
  double cluster_radius_m = 0.25;  // a cluster: the points within this of its centre
  int min_points = 10;             // at least "10 observations" (paper 2, Table I): points and rays
  int max_clusters = 5;            // N_max
  double min_separation_m = 0.5;   // Δ_min: a source this near one found before is its stray rays
  // Where a source stands: the least-squares point of its inlier rays
  // (true, the ray tracer's layer 2), or the mean of its cluster's
  // intersection points (false: the triangulation baseline as published).
  bool refine_by_rays = true;
  // A source is heard in at least this share of the scans cast from within
  // max_range_m of it (those with an inlier ray among all such scans): a
  // source sounds on, where stray crossings catch a ray now and then. On
  // generated worlds (84, tests/accuracy/calibrate.py's sample) the
  // triangulated candidates heard in 10-20 % of such scans matched a true
  // source 21 % of the time, those heard in 20-30 % 76 %, in more 62-95 %.
  double min_heard_share = 0.2;
  // A ray is an inlier of a source when it aims within inlier_deg of it;
  // once the source is found, the rays within removal_deg (δψ, the DoA's
  // error) are its own and leave the pool.
  double inlier_deg = 5;
  double removal_deg = 10;

  void Read(JsonReader& reader, const boost::json::object* o, const std::string& path);
  Status Validate(const std::string& path) const;
  static constexpr std::initializer_list<const char*> kKeys = {
      "min_baseline_m", "min_crossing_deg", "max_range_m", "min_range_m", "path_clearance_m", "window_frames",
      "pair_stride_frames", "max_rays_considered", "cluster_radius_m", "min_points",
      "max_clusters", "min_heard_share", "inlier_deg", "removal_deg", "min_separation_m", "refine_by_rays"};
};

struct TriangulatedSource {
  Eigen::Vector2d position;  // mean of its points
  uint32_t points = 0;
  double spread_m = 0;       // RMS distance of its inlier rays' lines from the position
  uint32_t rays = 0;         // the rays aimed at it (inliers)
  double heard_share = 0;    // of the scans cast within range of it, those with an inlier
  // The smaller eigenvalue of Σ (I − u uᵀ) over the inliers' directions u:
  // how many rays' worth of crossing the position rests on along its
  // weakest axis (rays all from one line give about 0).
  double crossing = 0;
};

// Intersection points of rays, binned in blocks of half a cluster radius
// (count and sum of positions per block: the points' mean is kept, the
// block only indexes it). The points are not stored: they are a function
// of the rays, and come back from them after a restart (Rebuild).
// Sources are found by RANSAC over the rays, with every hypothesis tried so
// that the result is deterministic. The hypotheses are the dense places of
// the points: the cell whose neighbourhood (cluster_radius_m) holds the most
// points, its points' mean, those points removed, and so on (up to
// 4 N_max). Then, up to N_max times: the hypothesis whose inlier rays
// (aimed within inlier_deg, within max_range_m) cross best is refined to the
// least-squares point of its inliers (the point nearest to all their
// lines), and kept when its inliers number min_points and cross enough:
// the smaller eigenvalue of Σ (I − u uᵀ) reaches min_points, "10
// observations" along every axis. Its rays (within removal_deg) are then
// removed, so a
// source's rays cannot make a second source beside it, and one that lands
// within Δ_min of a source found before is taken as its stray rays, one
// within path_clearance_m of a robot position is not a source, nor one
// heard in fewer than min_heard_share of the scans cast within range. Crossings of the
// rays to two different sources gather along the robot's path, where they
// are aimed at only from along the path: many rays, little crossing.
class Triangulator {
 public:
  // `resolution`, `origin`: the site grid's (blocks of cluster_radius_m / 2
  // are laid on it).
  Triangulator(const TriangulationParameters& params, double resolution, Eigen::Vector2d origin);

  // Intersects `ray` with its session's window (the rays of every
  // pair_stride_frames-th frame of the last window_frames), adds the
  // points, and adds the ray to the window.
  void Add(const AudioRay& ray);
  // Adds a ray to its session's window without intersecting it: to bring
  // the window back after a restart (the rays of the last window_frames
  // frames, in order), so that the next ray meets what it would have met.
  void Remember(const AudioRay& ray);
  bool HasWindow(int64_t session_id) const { return windows_.count(session_id) > 0; }
  // Forgets a session's window (at its end).
  void EndSession(int64_t session_id);
  // The points again from every ray cast, in order (after a restart: the
  // points are not stored, the rays are). Windows are dropped after; each
  // comes back from the rays when its session casts again.
  void Rebuild(const std::vector<AudioRay>& rays);
  // Rays were loaded from storage: the points are to be rebuilt before use.
  void MarkStale() { stale_ = true; }
  // Rebuilds the points from `rays` (every ray cast) if they are stale.
  void EnsurePoints(const std::vector<AudioRay>& rays);
  // Before a session's rays are added: its window, if it has none (after a
  // restart), from the rays of its last window_frames frames before `seq`.
  void EnsureWindow(const std::vector<AudioRay>& rays, int64_t session_id, uint64_t seq);
  // `rays`: every ray cast (for the inlier test; at most
  // max_rays_considered of them, evenly taken, are tested).
  std::vector<TriangulatedSource> Clusters(const std::vector<AudioRay>& rays) const;

  struct PointBlock {
    uint32_t count = 0;
    double sum_x = 0, sum_y = 0;
  };
  // Blocks of cluster_radius_m / 2.
  const std::unordered_map<CellKey, PointBlock, CellKeyHash>& blocks() const { return blocks_; }
  double block_m() const { return block_m_; }
  Eigen::Vector2d BlockCorner(CellKey key) const { return origin_ + block_m_ * Eigen::Vector2d(key.x, key.y); }
  uint64_t points() const { return points_; }

 private:
  CellKey BlockOf(const Eigen::Vector2d& p) const;

  TriangulationParameters params_;
  double block_m_;
  Eigen::Vector2d origin_;
  std::unordered_map<CellKey, PointBlock, CellKeyHash> blocks_;
  uint64_t points_ = 0;
  bool stale_ = false;
  std::unordered_map<int64_t, std::deque<AudioRay>> windows_;  // per open session
  // Where rays were cast from, by block of path_clearance_m: for the
  // clearance test without a pass over every ray.
  std::unordered_map<CellKey, std::vector<Eigen::Vector2f>, CellKeyHash> path_;
  bool NearPath(const Eigen::Vector2d& at) const;
};

}  // namespace sonomap::mapping
