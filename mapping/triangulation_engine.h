#pragma once
// Triangulation (the baseline of Sasaki et al., as paper 2 runs it) as a
// mapping engine. Pure: no I/O, no threads, no clock.
//
// The rays are those of the ray-tracing engines (audio_rays.h: every
// prominent peak of the site's scan, MUSIC by default). Each meets the rays
// of its session's last `window_frames` frames whose robot positions are at
// least `min_baseline_m` away and whose directions cross at least
// `min_crossing_deg` apart; the intersections in front of both rays within
// `max_range_m` are the points (source_clustering.h). Sources are the
// consensus clusters of the points (at least `min_points`, "10
// observations", within `cluster_radius_m`, at most N_max): the outliers
// RANSAC would reject are the points no cluster takes. A source stands at
// the mean of its cluster's points (`refine_by_rays` false by default here:
// the baseline as its paper describes it; the ray tracer's layer 2 takes
// the least-squares point of the rays instead). Each source is
// `on_wall` when its position is within ε_r of an occupied cell of the prior
// map; its probability is 1 − exp(−points / min_points). The sources are
// found again every `cluster_every_frames` frames and at each session's
// end. Only the rays are stored; the points are made again from them.
//
// The walls play no part: triangulation finds off-wall sources the laser
// does not see, but needs the robot to hear a source from well apart.

#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "mapping/audio_rays.h"
#include "mapping/mapping_engine.h"
#include "mapping/source_clustering.h"

namespace sonomap::mapping {

struct TriangulationEngineParameters {
  RayPicking picking;
  double r_max_m = 3.0;          // for the rays' hit points (REST's rays)
  // As source_clustering.h's but min_heard_share 0.1: this engine's sources
  // feed the fused confidence, which weighs the share (source_fusion.h), so
  // it cuts only what is seldom right. Each scan's peaks are shared among
  // the sources in range: a real source among four or five of like level
  // is heard in a fifth of the scans or less. On 100 generated worlds
  // (seeds 600000-600059, 900000-900039) the sources heard in 10-15 % of
  // the scans in range matched a true source 3 of 19 times, in 15-20 % 6
  // of 16, in 20-30 % 14 of 22, in more 161 of 176; at 0.1 rather than 0.2
  // the fused answer found 145 rather than 142 of 169 audible sources, at
  // the same precision (0.90; fitted on one half, checked on the other).
  // The three-layer engine's layer 2 keeps 0.2: its off-wall sources at 0.1
  // cost it precision (0.70 to 0.64 on the first 60) for no recall.
  TriangulationParameters triangulation = [] {
    TriangulationParameters p;
    p.min_heard_share = 0.1;
    return p;
  }();
  double epsilon_r_m = 0.5;      // on-wall within this of an occupied cell
  int cluster_every_frames = 50; // the sources found again every 5 s of frames (and at each session's end)

  static Result<TriangulationEngineParameters> FromJson(std::string_view json_object);
};

class TriangulationEngine : public MappingEngine {
 public:
  static Result<std::unique_ptr<TriangulationEngine>> Create(const SiteContext& site);

  std::string name() const override { return "triangulation"; }
  Status AddFrame(const FrameOrigin& origin, const sensor::Frame& frame, ChangeSet& changed) override;
  Status EndSession(int64_t session_id, ChangeSet& changed) override;
  std::string CellBytes(CellKey key) const override;
  Status LoadCell(CellKey key, std::string_view bytes) override;
  std::string StateBytes() const override;
  Status LoadState(std::string_view bytes) override;
  std::vector<MapSource> MapSources() const override;
  // Triangulated from that session's rays alone (its points made again):
  // a source the site's other sessions heard is not this one's.
  std::vector<MapSource> SessionSources(int64_t session_id) const override;
  std::vector<MapRay> Rays(std::optional<int64_t> session_id) const override;
  std::string Note() const override;
  std::string EmptyReason() const override;
  // "points": intersection points per cell.
  std::vector<std::string> LayerNames() const override { return {"points"}; }
  Result<LayerGrid> Layer(const std::string& name) const override;

  const TriangulationEngineParameters& parameters() const { return params_; }
  uint64_t points() const { return triangulator_.points(); }

 private:
  TriangulationEngine(TriangulationEngineParameters params, const OccupancyGrid& grid);
  std::vector<MapSource> ToMapSources(const std::vector<TriangulatedSource>& clusters) const;

  TriangulationEngineParameters params_;
  OccupancyGrid grid_;
  RayTracer tracer_;
  mutable Triangulator triangulator_;
  RayLog log_;
  std::vector<TriangulatedSource> sources_;  // the last clustering's
  uint64_t frames_traced_ = 0, frames_without_scan_ = 0, frames_since_clusters_ = 0;
  std::string missing_scan_;
  std::vector<AudioRay> frame_rays_;
};

}  // namespace sonomap::mapping
