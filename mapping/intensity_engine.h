#pragma once
// Radiated sound intensity maps with directivity (paper 1), as a mapping
// engine. Pure: no I/O, no threads, no clock.
//
// For each frame, from its calibrated SRP scan J_n (Pa², the band's mean
// square pressure at the array, robot_agent/doa/doa_pipeline.h):
//  1. each azimuth θ_n (robot frame) takes the laser ray, front or back,
//     whose hit point is seen from the robot's centre at the bearing nearest
//     θ_n; its range ρ_n is that hit point's distance from the centre;
//  2. ρ_n outside [d_min, d_max] is skipped; otherwise the hit point gives
//     the cell (the prior grid's, extended without bound: CellKey) and β,
//     the world angle at which the robot is seen from the cell, which picks
//     one of T sectors [2π(t−1)/T, 2πt/T);
//  3. the observation z = (ρ_n/ρ0)² J_n is the mean square pressure the
//     source radiates at ρ0 towards the robot; it updates the scalar Kalman
//     filter of that sector in the cell and in every cell whose centre is
//     within δ of it. (With the session's array geometry, z is refined: see
//     `correct_array_response` below.)
//
// Choices the paper leaves open, made here (each configurable):
//  - Units: the filter runs on levels, L = 10 log10(z / (20 µPa)²) dB SPL at
//    ρ0, so P(α,0) = 20, σ(α,0) = 10, q = 10 and r = 0.05 of Table I read as
//    dB and dB². A level is also reported re 1 m: L − 20 log10(1 m / ρ0).
//  - Cells behind the first laser hit are not updated (the paper's hit cell
//    only): the laser's first return is the surface that radiates or
//    reflects towards the robot.
//  - "distance < δ": cells whose centres are within δ (inclusive, 1e-9 m
//    tolerance) of the hit cell's centre; with δ = one cell that is the cell
//    and its 4-neighbours.
//  - Which azimuths are mapped: only those within `peak_halfwidth_steps`
//    of one of the scan's peaks, not the whole scan as in the paper. The
//    peaks are the engine's own: the scan's local maxima standing
//    `peak_prominence_db` (1 dB) above the lower minimum within 45° on
//    either side. Not the agent's list, whose rules are relative to the
//    strongest peak: a source twice as far away is 6 dB down and would never
//    be mapped. 1 dB is five times the scan's own noise: an SRP scan
//    averages |beam|² over its STFT bins and frames, so in a diffuse field
//    its power at each azimuth scatters by 1/sqrt(N), N the independent
//    (bin, window) pairs (the default processing: 101 bins of 1-5 kHz, ten
//    25 ms windows at a 10 ms hop, about five independent: N ≈ 500, 0.2 dB).
//    A peak that prominent is a direction sound comes from, not the
//    estimate's scatter; more would lose the weak sources of reverberant
//    rooms, where the diffuse field fills the scan to within a dB or two of
//    their peaks, and the weak reflections it lets through map well below
//    the sources. A
//    small array's main lobe is wide (0.31 m at 1 kHz: some 60°), so the
//    azimuths just beside a source's body pass it and hit the surfaces
//    behind it at two or three times the range, where (ρ/ρ0)² adds 6-10 dB:
//    the map's maximum moves behind the source, the more so the more the
//    diffuse field fills the scan. 0 restores the paper's rule.
//  - J_n is the excess over the scan's median power (`subtract_scan_floor`):
//    what reaches the array from every direction (diffuse noise,
//    reverberation, sidelobes) does not fall off with ρ, and (ρ/ρ0)² would
//    credit it to far surfaces. An azimuth not above the floor is skipped.
//  - The distance in z is the slant one, from the hit point at its laser's
//    height to the array (`use_heights`), and with the session's array
//    geometry z = J_n / (K ρ0²), K the delay-and-sum beam's response to a
//    point source at the hit point (`correct_array_response`,
//    array_response.h): near a source below the array the horizontal far-
//    field steering reads several dB low, which would bend every profile
//    towards the sectors seen from afar.
//  - Sources: local maxima of max_t P over cells with more than K_min
//    updates, by non-maximum suppression within `source_separation_m`,
//    strongest first. A source is then its extent, the observed cells within
//    `source_extent_m` of the maximum: its position is their centroid
//    weighted by updates × linear level (where the hits concentrate, not the
//    one cell whose last observation was loudest, which one late reading
//    decides), and its sector profile pools theirs
//    since each cell is hit from the robot positions whose DoA ray reaches
//    it and so shows one side only. Per sector the profile is the mean
//    level of the extent's cells weighted by their filters' information
//    1/σ (`sector_profile`): cells seen from near outweigh those seen only
//    from afar. (The loudest cell per sector, and the count-weighted mean
//    power, are the other two choices: the first takes the one reading a
//    far, grazing observation pushed up; the second lets the many far
//    observations of a wall source's sides outweigh the few near ones.)
//    The main radiation direction interpolates the pooled profile: a
//    parabola (in dB) through the strongest observed sector and its two
//    neighbours when both were observed, else the power-weighted circular
//    mean with the one that was, each sector's level placed at the angle it
//    was observed from (the filtered mean of β), not at its middle.
//  - The measurement noise grows with the distance (`noise_grows_with_range`):
//    r(ρ) = r (ρ/ρ0)², r being Table I's for an observation made at ρ0.
//    The direct sound falls off as 1/ρ² while what else the beam takes in
//    (reverberation, reflections, another source's skirt) does not, so a
//    far observation is that much less certain; in the paper's filter
//    (K = 0.995) each sector holds its last observation, from wherever it
//    was made. The prior's variance is scaled by r(ρ)/r at the first
//    update, so it weighs as much against a far first observation as
//    Table I's does against one at ρ0 (with r constant: the paper's filter).
//  - K_min holds against one session's updates of a cell, not the sum over
//    sessions: a cell is a candidate once some session on its own updated
//    it more than K_min times. Summed, the reflections a wall returns pass
//    K_min once a few sessions have each passed it (two runs of one
//    corridor put seven 27-33 dB "sources" on its outer walls, none of
//    which either run found alone); a later session that passes a source
//    briefly still hears it (its sectors, below).
//  - What one session heard (SessionSources): the same search over the
//    sectors that session's frames updated last. With q = 10 dB² added
//    before every update a sector's estimate forgets within a few
//    observations (K ≥ 0.5 up to 1 m, 0.1 at 3 m), so those are mostly the
//    session's own; the site's map keeps every sector's latest estimate,
//    whoever made it.
//
// Memory: an observed cell holds its update counts (all, and the best one
// session's), the open sessions' counts and T (level, variance, count,
// observed-from angle, last session) records: 12 + 24 T bytes stored
// (156 B at T = 6) and 12 more per open session that updated it, and in memory about 240 B with the hash map's node and
// the vector of 24-byte records (sonomap-bench-mapping measures it);
// unobserved cells cost nothing.

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "mapping/array_response.h"
#include "mapping/mapping_engine.h"
#include "mapping/scan_peaks.h"

namespace sonomap::mapping {

// How a source's sector profile pools its extent's cells, per sector: the
// loudest cell's estimate; the count-weighted mean power; or the
// inverse-variance weighted mean level (the filters' own weights).
enum class SectorProfile { kLoudest, kCountWeighted, kInverseVariance };
const char* SectorProfileName(SectorProfile profile);
std::optional<SectorProfile> ParseSectorProfile(std::string_view name);

struct IntensityParameters {
  int sectors = 6;                  // T
  double d_min_m = 0.5;             // range gate of the laser ray
  double d_max_m = 6.0;
  double delta_m = 0.05;            // neighbourhood of the hit cell
  double rho0_m = 0.05;             // reference distance of the estimate
  double process_noise_db2 = 10;    // q, added to σ before each update
  double measurement_noise_db2 = 0.05;  // r
  double initial_level_db = 20;     // P(α, 0)
  double initial_variance_db2 = 10;  // σ(α, 0)
  int min_updates = 100;            // K_min: cells with fewer are not sources
  double source_separation_m = 0.5;  // non-maximum suppression radius
  double source_extent_m = 0.25;    // a source's cells around its maximum (position, profile)
  sensor::DoaMethod method = sensor::DoaMethod::kSrp;  // the scan it reads (calibrated SRP)
  // Map only the azimuths within this many steering steps of one of the
  // scan's peaks (see the header); 0 maps every azimuth, as the paper does.
  double peak_halfwidth_steps = 1.5;
  // The peaks: the scan's local maxima at least this far (dB) above the
  // lower minimum within 45° either side; 0 takes the agent's peak list.
  double peak_prominence_db = 1.0;
  // K_min counts the updates of a source's whole extent (true) instead of
  // its maximum's cell (false, the paper's). True finds sources passed only
  // briefly (their updates spread over the extent, few in any one cell) but
  // lets a single noisy cell's neighbours carry it through: off by default,
  // as the paper.
  bool min_updates_over_extent = false;
  // A source's sector profile from its extent's cells (see the header).
  SectorProfile sector_profile = SectorProfile::kInverseVariance;
  // The measurement noise r grows with the observation's distance as
  // (ρ/ρ0)² (r is Table I's at ρ0; see the header); false: r at any range.
  bool noise_grows_with_range = true;
  // Map J_n minus the scan's median power (see the header); false maps J_n.
  bool subtract_scan_floor = true;
  // The observation's distance is the slant one, from the hit point at its
  // laser's height to the array's height (the session's Hello); false: the
  // laser's horizontal range, as in the paper.
  bool use_heights = true;
  // Divide the scan by the array's response to a source at the hit point
  // (near field and elevation, array_response.h) instead of multiplying by
  // the slant (ρ/ρ0)²; needs the session's array geometry.
  bool correct_array_response = true;

  // From the site's "intensity" object (keys as above; unknown keys and bad
  // values are errors naming the key). "{}" or empty gives Table I.
  static Result<IntensityParameters> FromJson(std::string_view json_object);
  Status Validate() const;
};

struct SectorEstimate {
  float level_db = 0;     // at ρ0, dB SPL
  float variance_db2 = 0;
  uint32_t count = 0;     // updates of this sector; 0 = never observed
  // Where in the sector the robot was seen from: β minus the sector's start,
  // radians, filtered with the level's gains (their weighted mean).
  float observed_from_rad = 0;
  int64_t last_session = 0;  // the session whose frame updated it last (0: unknown)
};

struct IntensitySource {
  double x = 0, y = 0;               // world, metres (the cell's centre)
  CellKey cell;
  double level_db = 0;               // max over sectors, at ρ0, dB SPL
  double level_db_re_1m = 0;         // the same at 1 m
  std::optional<double> direction;   // main radiation direction, world radians (none: nothing observed)
  std::vector<SectorEstimate> sectors;
  uint32_t updates = 0;
};

class IntensityEngine : public MappingEngine {
 public:
  static Result<std::unique_ptr<IntensityEngine>> Create(const SiteContext& site);

  std::string name() const override { return "intensity"; }
  Status AddFrame(const FrameOrigin& origin, const sensor::Frame& frame, ChangeSet& changed) override;
  Status EndSession(int64_t session_id, ChangeSet& changed) override;
  // A cell's stored form: a header (kCellMagic, the format version and
  // the sector count T, so that a cell of another layout or sector count is
  // refused by name, not read wrongly), the updates, T sector records, the
  // best session's updates and the open sessions'. LoadCell also reads the
  // unversioned layouts stored before the header, told apart by size.
  std::string CellBytes(CellKey key) const override;
  Status LoadCell(CellKey key, std::string_view bytes) override;
  // The state: how many frames were mapped and how many had no usable scan.
  std::string StateBytes() const override;
  Status LoadState(std::string_view bytes) override;
  std::string Note() const override;
  std::string EmptyReason() const override;

  // Strongest first; with `session`, from the sectors that session updated
  // last only (with K ≈ 1, Table I's gain, those hold its own observations).
  std::vector<IntensitySource> Sources(std::optional<int64_t> session = std::nullopt) const;
  std::vector<MapSource> MapSources() const override;
  std::vector<MapSource> SessionSources(int64_t session_id) const override;
  // The laser's hits within [d_min, d_max] of the robot (the surfaces it
  // would have heard from), and the open floor the rays crossed within
  // d_max (a source standing there would have been heard too), sampled a
  // change block (cell_key.h, SeenBlock) apart. Each at the least level a
  // source there would have needed to be heard: its direct sound at the
  // array, (1 m / ρ)² of its level re 1 m, as strong as all the scan
  // already holds from that azimuth (the 3 dB a scan peak needs, the
  // audible rule of robot_agent/scenarios/FORMAT.md). So the diffuse field
  // and a louder source in the same direction both raise it; without a
  // calibrated scan, kHeardAnything.
  void SeenCells(const FrameOrigin& origin, const sensor::Frame& frame, SeenLevels& seen) const override;
  const IntensityParameters& parameters() const { return params_; }
  size_t observed_cells() const { return cells_.size(); }
  // "max" (max over observed sectors) and "1".."T" (sector t, counter-
  // clockwise from +x), dB re 1 m, cells with more than K_min updates.
  std::vector<std::string> LayerNames() const override;
  Result<LayerGrid> Layer(const std::string& name) const override;
  // The max-over-sectors level of a cell, if observed (by `session`, when given).
  std::optional<double> MaxLevel(CellKey key, std::optional<int64_t> session = std::nullopt) const;
  // The updates of a cell that K_min is held against: the most any one
  // session made (open sessions so far); 0 for an unobserved cell.
  uint32_t Evidence(CellKey key) const;

 private:
  struct Cell {
    uint32_t updates = 0;  // by every session
    // K_min is a session's evidence, not the site's: a wall cell that two
    // sessions hit 60 times each from reflections is not a source, though
    // 120 > K_min. The most updates any one session made, and the counts of
    // the sessions still open that updated the cell (usually one; several
    // robots at once each have theirs).
    uint32_t best_session_updates = 0;
    std::vector<std::pair<int64_t, uint32_t>> open_sessions;
    std::vector<SectorEstimate> sectors;
  };
  IntensityEngine(IntensityParameters params, const OccupancyGrid& grid);
  Eigen::Vector2d CellCentre(CellKey key) const;
  CellKey KeyOf(const Eigen::Vector2d& world) const;
  // The array's height above the laser's scan plane (0 when unknown).
  double HeightAboveHit(const FrameOrigin& origin, const std::string& laser) const;
  void ScanPeaks(const sensor::AudioScan& scan, std::vector<double>& azimuths);
  const ArrayResponse* ResponseFor(const FrameOrigin& origin, const sensor::AudioScan& scan, double rise);
  std::vector<MapSource> ToMapSources(const std::vector<IntensitySource>& sources) const;
  std::optional<double> MainDirection(const std::vector<SectorEstimate>& sectors) const;
  void Update(CellKey key, int sector, float level_db, float observed_from_rad, double noise_db2, int64_t session,
              ChangeSet& changed);

  IntensityParameters params_;
  double resolution_;
  Eigen::Vector2d origin_;
  int width_, height_;  // the prior map's, for layers
  std::vector<CellKey> neighbourhood_;  // offsets within δ, (0, 0) first
  std::unordered_map<CellKey, Cell, CellKeyHash> cells_;
  uint64_t frames_mapped_ = 0, frames_without_scan_ = 0;
  std::string missing_scan_;  // what the last refused frame lacked
  std::optional<LevelBand> band_;  // of the frames mapped (the levels' band)
  // Per-frame scratch, kept to avoid allocating: the nearest ray per azimuth.
  std::vector<double> best_gap_, best_range_;
  std::vector<uint8_t> best_laser_;  // index into the frame's lasers
  std::vector<double> laser_rise_;
  std::vector<const ArrayResponse*> laser_response_;
  struct CachedResponse {
    std::vector<Eigen::Vector3d> microphones;
    double speed_of_sound;
    std::shared_ptr<const ArrayResponse> response;
  };
  // The array responses each open session uses (one per laser height),
  // built at its first frame and kept to its end, shared by content between
  // sessions of one geometry (a fleet's robots): a session's tables are
  // built once, however many sessions and lasers interleave. A function of
  // the sessions' Hellos, so not part of the engine's state.
  std::map<int64_t, std::vector<CachedResponse>> session_responses_;
  // The cells each open session has updated (their Cell::open_sessions
  // entries go at its end); rebuilt from the cells when they are loaded.
  std::unordered_map<int64_t, std::vector<CellKey>> open_session_cells_;
  std::vector<uint8_t> near_peak_;
  std::vector<uint32_t> marked_prefix_;
  std::vector<double> peak_azimuths_;
  ScanPeakFinder peak_finder_;
  std::vector<float> floor_scratch_;
};

}  // namespace sonomap::mapping
