#pragma once
// The mapping-engine seam (shaped like Cartographer's
// range_data_inserter_interface.h). An engine is made for one site, with the
// site's prior map and its parameters; it is then given the site's frames in
// commit order and the ends of sessions, and reports the cells each update
// changed. Pure: no I/O, no threads, no clock. Everything it holds must be a
// function of what it was given, so that replaying the stored frames gives
// the same state bit for bit (the feed, server/ingest/map_feed.h, relies on
// it for crash recovery and rebuilds).
//
// Persistence is by cell: the feed stores CellBytes of every changed cell and
// StateBytes (whatever is not per cell) with a watermark, and a new engine is
// brought back with LoadState and LoadCell.

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/occupancy_grid.h"
#include "common/status.h"
#include "sensor/frame.h"
#include "sensor/session_shape.h"
#include "mapping/cell_key.h"

namespace sonomap::mapping {

// Which session a frame belongs to, and what that session declared in its
// Hello (the array, the lasers and their heights): null when unknown, and
// then engines assume a planar world.
struct FrameOrigin {
  int64_t session_id = 0;
  std::string robot;
  std::shared_ptr<const sensor::SessionShape> shape;
};

// The frequency band a level was measured in: the STFT bins the scans
// integrated (sensor::AudioScan's band_min_hz..band_max_hz). A level in dB
// SPL is only comparable with one of the same band; `mixed` when the frames
// behind it had different bands (then min..max is their union).
struct LevelBand {
  double min_hz = 0, max_hz = 0;
  bool mixed = false;
  bool operator==(const LevelBand&) const = default;
};
// How a level in `band` is labelled for people: "dB SPL re 1 m, 1-5 kHz"
// (the band's union and "mixed bands" when the frames' differ; without a
// band, "dB SPL re 1 m").
std::string LevelUnit(const std::optional<LevelBand>& band);

// A source as any engine reports it (REST, the viewer, the report).
struct MapSource {
  double x = 0, y = 0;                  // world, metres
  std::optional<double> level_db;       // radiated level re 1 m, dB SPL (engines that measure it)
  std::optional<LevelBand> level_band;  // the band level_db was measured in
  std::optional<double> direction;      // main radiation direction, world radians
  struct Sector {
    double from = 0, to = 0;            // world radians
    double level_db = 0, variance_db2 = 0;
    uint32_t count = 0;                 // 0: never observed
  };
  std::vector<Sector> sectors;
  double confidence = 0;                // in [0, 1], engine-defined
  // The probability engines' (ray tracing, triangulation): the source's
  // probability, how many cells (or intersection points) its cluster holds,
  // and whether it stands on what the laser sees.
  std::optional<double> probability;
  std::optional<uint32_t> cluster_size;
  std::optional<bool> on_wall;
  // Triangulation's evidence (source_clustering.h, TriangulatedSource): the
  // rays aimed at the source, and the share of the scans cast within range
  // of it that heard it.
  std::optional<uint32_t> rays;
  std::optional<double> heard_share;
  // The fused sources' (source_fusion.h): the position's uncertainty
  // (metres), "on_wall", "free_standing" or "unseen", and the engines that
  // found the source; empty elsewhere.
  std::optional<double> uncertainty_m;
  std::string placement;
  std::vector<std::string> engines;
};

// An audio ray as the ray engines keep it (REST's rays, the viewer).
struct MapRay {
  int64_t session_id = 0;
  uint64_t seq = 0;
  double x = 0, y = 0;       // the robot, world metres
  double azimuth = 0;        // world radians
  double strength_db = 0;    // the peak over its scan's median
  std::optional<double> hit_range_m;  // the first occupied cell along it within r_max
  std::string rejection;     // "accepted" or why it was rejected (audio_rays.h)
  int layer = 0;             // the layer that rejected it; 0 accepted
};

// One layer of a map: values row-major over the prior map's cells (y up),
// NaN where the map holds nothing.
struct LayerGrid {
  std::vector<float> values;
  std::string unit;         // "dB SPL re 1 m, 1-5 kHz" (LevelUnit), "probability", "points"
  std::string description;  // for titles and legends
};

class MappingEngine {
 public:
  virtual ~MappingEngine() = default;
  // A short lower-case name: the engine's key in storage and REST ("intensity").
  virtual std::string name() const = 0;

  // One frame, after every frame committed before it. Adds each cell it
  // changed to `changed`. An error (a frame the engine cannot use) leaves the
  // map as it was (the engine may count it, for Note()).
  virtual Status AddFrame(const FrameOrigin& origin, const sensor::Frame& frame, ChangeSet& changed) = 0;
  // The cells this frame let the robot observe: where it would have heard
  // a source had there been one, and how loud it would have had to be
  // (cell_key.h, SeenLevels), for change detection: a source that is gone
  // from where a session looked has disappeared, and one a louder source
  // masked when a session looked is not new when the next hears it. Adds
  // to `seen`.
  virtual void SeenCells(const FrameOrigin& origin, const sensor::Frame& frame, SeenLevels& seen) const {
    (void)origin, (void)frame, (void)seen;
  }
  // The session has ended (after its last frame).
  virtual Status EndSession(int64_t session_id, ChangeSet& changed) = 0;

  // The stored form of one cell; empty when the cell holds nothing (then it
  // is deleted from storage).
  virtual std::string CellBytes(CellKey key) const = 0;
  virtual Status LoadCell(CellKey key, std::string_view bytes) = 0;
  // The state that is not per cell (empty when there is none).
  virtual std::string StateBytes() const = 0;
  virtual Status LoadState(std::string_view bytes) = 0;

  // The sources the map shows now, strongest first.
  virtual std::vector<MapSource> MapSources() const { return {}; }
  // The sources as one session heard them: from what its own frames last
  // set in the map, strongest first (the feed keeps them at its end).
  virtual std::vector<MapSource> SessionSources(int64_t session_id) const {
    (void)session_id;
    return MapSources();
  }
  // The rays an engine cast (for one session, or all), in the order cast.
  virtual std::vector<MapRay> Rays(std::optional<int64_t> session_id) const {
    (void)session_id;
    return {};
  }
  // Why the map is empty when its input cannot make one ("" otherwise),
  // e.g. frames without the scan the engine reads.
  virtual std::string Note() const { return ""; }
  // Why the engine found no source although it had input (the PNG renders
  // and the viewer say it), e.g. "raytrace: 92 rays, all rejected (near
  // wall 41, wall occlusion 51)"; "" when it has sources or no input.
  virtual std::string EmptyReason() const { return ""; }

  // The map as layers on the cells of the site's prior map (same origin,
  // resolution and size), by name; an unknown name is an error that lists
  // the names.
  virtual std::vector<std::string> LayerNames() const { return {}; }
  virtual Result<LayerGrid> Layer(const std::string& name) const {
    return Status::Error("layer \"" + name + "\": engine " + this->name() + " has no layers");
  }
};

// What the feed publishes of an engine after each store (what is durable).
struct MapSnapshot {
  std::vector<MapSource> sources;
  std::string note;  // MappingEngine::Note()
};

// What an engine is made from: the site, its prior map and its parameters.
struct SiteContext {
  int64_t site_id = 0;
  std::string site;
  OccupancyGrid prior_map;
  // The site's engine parameters, a JSON object keyed by engine name; "{}"
  // gives every engine its defaults (the papers' Table I). Per-site values
  // are stored and changed with the engines that read them.
  std::string parameters = "{}";
};

// The site's parameters for one engine: its object as JSON text, "" when
// the site gives none (then the engine takes its defaults).
Result<std::string> EngineParameters(const SiteContext& site, const std::string& engine);

// Makes the engines of a site (one per method the server runs).
using EngineFactory = std::function<std::vector<std::unique_ptr<MappingEngine>>(const SiteContext& site)>;

}  // namespace sonomap::mapping
