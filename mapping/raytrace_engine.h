#pragma once
// Audio ray tracing (paper 2, three-layered selective audio ray tracing) as
// two mapping engines on one implementation. Pure: no I/O, no threads, no clock.
//
//  - "raytrace": three-layered selective audio ray tracing.
//  - "raytrace_plain": the conventional ray tracing it is compared with
//    (Kallakuri et al.): every ray's cone accumulates, nothing is rejected.
//
// Per frame: the rays (audio_rays.h: every prominent peak of the site's
// scan, MUSIC by default, above T_l or T_h), each with its cone G(f) of
// visible occupied cells within ψ_w ± δψ and r_max. An accepted ray adds
// l_ij = N((ψ_w − arg(p_ij − p_r)) / δψ | 0, 1) to L_ij of each cell of its
// cone (a cell reached by several sub-rays counts once); the probability
// map is L̄_ij = 1 − exp(−α_s L_ij), α_s calibrated on the map by default
// (`calibrate_alpha`: the most likely cell reads 0.99).
//
// The three layers (raytrace only), each rejection kept with the ray:
//  1. Every frame: CASE 1 (wall occlusion): G(f)'s cells split into
//     connected sets (8-neighbours, or neighbouring sub-rays' hits on one
//     surface or less than Δ_min apart in range: a machine and the wall
//     just behind it are one obstruction); the ray is rejected when no set
//     takes ε1 of the cone's sub-rays (a cone that ends on nothing within
//     r_max covers nothing). CASE 2 (near a wall): rejected when
//     sqrt(var X + var Y) over G(f)'s cells exceeds ε2 beyond the spread
//     the cone must have at its range r, r·tan δψ / √3 (a wall across the
//     ray): the paper's rule for a cone running along a wall, which taken
//     alone rejects every ray at a wall source from beyond 1.5 m. CASE 3
//     (reflection, the image model; the paper leaves the rule to us): each
//     sub-ray's hit is mirrored about the surface there (its normal from
//     the occupied cells around it) and traced on to its first occupied
//     cell Q. The sub-ray is explained as a reflection when Q is in the
//     robot's direct view and another ray of the same scan, at least as
//     strong, points at Q within δψ: the robot hears that source directly,
//     and this ray is its image in the surface. ψ̂+ is the part of the cone
//     whose hits are not so explained; the ray is rejected when
//     |ψ̂+| / (2δψ) < ε3 (the paper's inequality).
//  2. Every `layer2_every_frames` frames (5 s) and at a session's end:
//     the rays (all, also those layer 1 rejected: triangulation needs no
//     wall) are triangulated (source_clustering.h); a cluster whose centre
//     is farther than ε_r from the nearest occupied cell, on a free cell of
//     the prior map, with most rays aimed at it reaching it before any
//     wall, is an off-wall source, localised by triangulation (behind a
//     wall is an image: the reflective corridor's mirror source
//     triangulates well). The rays "having triangulation points" of it are
//     rejected, past and future: the choice made here is every ray that
//     passes within δψ of the source before its hit point (a ray so aimed
//     meets the others there), which needs no store of which pairs met.
//  3. At the session's end: with the map's clusters (all of them, also those
//     under the source threshold: the source a low wall hid may be the
//     weaker) and the off-wall sources, a ray
//     of that session is rejected when a source lies within ε_L1 of its
//     direction and farther than its hit point p_Γ by more than ε_L2 (it
//     hit a low or transparent wall in front of a source). Then the map is
//     re-clustered (sources are always clustered from the current map).
//
// Sources: weighted k-means (source_clustering.h) over the cells whose
// L̄ ≥ `cell_probability`, weights L̄, at most N_max clusters Δ_min apart; a
// cluster whose most probable cell reaches `source_probability` is a
// source, at its weighted centre, on the wall. With the layers, only a
// cluster that triangulation confirms (paper 2, Sect. II-B.2: layer 2 takes
// the sources from triangulation, ray tracing places the on-wall ones; what
// nothing triangulates is the stray hits of reflections and DoA errors):
// an on-wall triangulated source of layer 2's last run lies within Δ_min
// of it, or its own rays triangulate it. Layer 2's clusters need rays
// within inlier_deg (5°) of one point, which the wide DoA errors of a
// small array or a wall's reflections deny most wall sources; the rays
// that reach a cluster (accepted, aimed within δψ of its centre, not
// stopped by a wall Δ_min before it), at least min_points of them from
// directions at least min_crossing_deg apart, confirm it when their
// least-squares point lies within Δ_min of it (an image behind the wall
// draws rays that meet behind it).
// A source stands at the mean of its cluster's cells weighted by L
// (`position_weight` likelihood), not by the k-means weights L̄: with α_s
// calibrated, every cell near a source reads nearly 1, and the L̄-weighted
// mean is the middle of the saturated patch, which the cone's spread along
// the wall and the box's faces skew; L peaks where the rays agree. Off-wall sources (raytrace)
// follow, at their triangulated position, with probability
// 1 − exp(−points / min_points) (as L̄, each min_points intersections
// counting one).
//
// Rays are stored in record blocks (cell_key.h), the map cells as L and the
// count of rays that reached them; the triangulation's points are not
// stored but made again from the rays after a restart. Everything is a function of the frames in commit order: replaying
// them gives the same map bit for bit.

#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "mapping/audio_rays.h"
#include "mapping/mapping_engine.h"
#include "mapping/source_clustering.h"

namespace sonomap::mapping {

struct RaytraceParameters {
  RayPicking picking;
  double r_max_m = 3.0;
  double delta_psi_deg = 10;   // δψ
  double alpha_s = 1.0;
  // α_s from the map itself, by the rule of paper 2, Sect. II-C for learning
  // it: the most likely cell reads `calibrated_top_probability`. Table I's
  // α_s = 1 was set for the paper's rate of scans; at 10 scans a second
  // every cell a few rays reach reads 1.00, and the probability threshold
  // no longer tells a source from a stray. False: α_s as given.
  bool calibrate_alpha = true;
  double calibrated_top_probability = 0.99;
  // Layer 1.
  double epsilon1 = 0.7;
  double epsilon2_m = 0.15;
  double epsilon3 = 0.6;
  // Layer 2.
  double epsilon_r_m = 0.5;
  int layer2_every_frames = 50;  // 5 s of frames at 10 Hz (and at each session's end)
  TriangulationParameters triangulation;
  // Layer 3.
  double epsilon_l1_deg = 10;
  double epsilon_l2_m = 0.3;
  // Sources.
  int n_max = 5;
  double delta_min_m = 0.5;
  double cell_probability = 0.5;
  double source_probability = 0.5;
  // Where a source stands in its cluster: the mean of the cells weighted by
  // L̄, the k-means weights (paper 2; "probability"), or by L
  // ("likelihood"; see the header).
  bool position_weight_likelihood = true;

  // From the engine's JSON object (keys as the members; "picking" and
  // "triangulation" keys sit in the same object: RayPicking::kKeys,
  // TriangulationParameters::kKeys). `layers` false refuses the layers'
  // keys (raytrace_plain has none).
  static Result<RaytraceParameters> FromJson(std::string_view json_object, const std::string& engine, bool layers);
  Status Validate(const std::string& engine) const;
};

class RaytraceEngine : public MappingEngine {
 public:
  enum class Kind { kThreeLayer, kPlain };
  static Result<std::unique_ptr<RaytraceEngine>> Create(const SiteContext& site, Kind kind);

  std::string name() const override { return kind_ == Kind::kThreeLayer ? "raytrace" : "raytrace_plain"; }
  Status AddFrame(const FrameOrigin& origin, const sensor::Frame& frame, ChangeSet& changed) override;
  Status EndSession(int64_t session_id, ChangeSet& changed) override;
  std::string CellBytes(CellKey key) const override;
  Status LoadCell(CellKey key, std::string_view bytes) override;
  std::string StateBytes() const override;
  Status LoadState(std::string_view bytes) override;
  std::vector<MapSource> MapSources() const override;
  // From that session's accepted rays alone, with the off-wall sources its
  // own rays triangulate (OwnRaysMeetAt).
  std::vector<MapSource> SessionSources(int64_t session_id) const override;
  std::vector<MapRay> Rays(std::optional<int64_t> session_id) const override;
  std::string Note() const override;
  std::string EmptyReason() const override;
  // "probability": L̄ on the prior map's cells.
  std::vector<std::string> LayerNames() const override { return {"probability"}; }
  Result<LayerGrid> Layer(const std::string& name) const override;

  const RaytraceParameters& parameters() const { return params_; }
  // L̄ of a cell (0 when no accepted ray reached it).
  double Probability(CellKey key) const;
  const std::vector<AudioRay>& rays() const { return log_.rays(); }
  // Counts of rays per rejection (index: RayRejection).
  std::vector<uint64_t> RejectionCounts() const;

 private:
  struct RayCell {
    double likelihood = 0;  // L
    uint32_t rays = 0;      // accepted rays whose cone reached it
  };
  struct OffWallSource {
    Eigen::Vector2d position;
    uint32_t points = 0;
  };
  RaytraceEngine(Kind kind, RaytraceParameters params, const OccupancyGrid& grid);
  // Adds (sign +1) or removes (−1) an accepted ray's cone from L.
  void Accumulate(const AudioRay& ray, int sign, ChangeSet& changed);
  // The same with the ray's cone already traced.
  void Accumulate(const AudioRay& ray, const Cone& cone, int sign, ChangeSet& changed);
  void AccumulateInto(const AudioRay& ray, std::unordered_map<CellKey, RayCell, CellKeyHash>& cells) const;
  RayRejection LayerOne(size_t index) const;
  bool PointsAt(const AudioRay& ray, const Eigen::Vector2d& source, double max_angle) const;
  bool PointsAtOffWallSource(const AudioRay& ray) const;
  void LayerTwo(ChangeSet& changed);
  // `all_clusters`: also those below source_probability.
  std::vector<MapSource> Cluster(const std::unordered_map<CellKey, RayCell, CellKeyHash>& cells, bool with_off_wall,
                                 bool all_clusters = false, std::optional<int64_t> session_id = std::nullopt) const;
  // Whether the rays of `kind` (of one session, or all) that reach a point
  // come from directions at least min_crossing_deg apart and meet, by least
  // squares, within Δ_min of it.
  bool OwnRaysMeetAt(const Eigen::Vector2d& centre, std::optional<int64_t> session_id, RayRejection kind) const;
  // α_s for these cells (calibrate_alpha).
  double Alpha(const std::unordered_map<CellKey, RayCell, CellKeyHash>& cells) const;

  Kind kind_;
  RaytraceParameters params_;
  OccupancyGrid grid_;
  RayTracer tracer_;
  Triangulator triangulator_;
  std::unordered_map<CellKey, RayCell, CellKeyHash> cells_;
  RayLog log_;
  std::vector<OffWallSource> off_wall_;
  std::vector<OffWallSource> confirmed_;  // on-wall triangulated sources (layer 2's last run)
  uint64_t frames_traced_ = 0, frames_without_scan_ = 0, frames_since_layer_two_ = 0;
  std::string missing_scan_;
  // Per-frame scratch.
  std::vector<AudioRay> frame_rays_;
  std::vector<Cone> cones_;
  mutable Cone cone_;
};

}  // namespace sonomap::mapping
