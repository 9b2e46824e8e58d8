#pragma once
// A site mapped in memory, without a server: the engines of engines.h over
// one or more sessions' frames, in order, as the server's feed gives them
// (server/ingest/map_feed.h), and the answers REST would give for them. For
// `sonomap-agent sources` and for scoring engines on generated worlds.
// Pure, like the engines: no I/O, no threads.

#include <cstdint>
#include <map>
#include <optional>
#include <memory>
#include <string>
#include <vector>

#include "common/status.h"
#include "mapping/map_source_json.h"
#include "mapping/mapping_engine.h"

namespace sonomap::mapping {

class OfflineSite {
 public:
  // The site's engines, all or those named in `engines` (each must be one of
  // EngineNames()); the site's parameters are checked first.
  static Result<std::unique_ptr<OfflineSite>> Create(SiteContext site, const std::vector<std::string>& engines = {});

  // One frame to every engine, after the frames before it. An engine that
  // cannot use it leaves its map as it was; Errors counts such frames (and
  // session ends).
  void AddFrame(const FrameOrigin& origin, const sensor::Frame& frame);
  // The session has ended: each engine's sources as the session heard them
  // are kept (REST's first_session and last_session come from them).
  void EndSession(int64_t session_id);

  const SiteContext& context() const { return site_; }
  const std::vector<std::unique_ptr<MappingEngine>>& engines() const { return engines_; }
  const MappingEngine* Find(const std::string& engine) const;
  uint64_t Errors(const std::string& engine) const;
  // Every engine's sources now, fused (source_fusion.h).
  std::vector<MapSource> FusedSources() const;

  // GET /api/v1/sites/{site}/sources?method=ENGINE as REST lists them: every
  // source of the map now (or, with `session`, as that session heard them at
  // its end), strongest first, with the sessions up to it that heard each.
  // ENGINE may be "fused" (source_fusion.h): the engines' answers as one.
  // Sources under `min_confidence` are left out; by default, as REST's,
  // kFusedConfidence for fused and 0 for an engine.
  std::vector<boost::json::object> ListedSources(const std::string& engine,
                                                 std::optional<int64_t> session = std::nullopt,
                                                 std::optional<double> min_confidence = std::nullopt) const;
  // GET /api/v1/sites/{site}/changes?method=ENGINE&from_session=A&to_session=B
  // with the default thresholds; an error when a session has not ended here.
  Result<boost::json::object> Changes(const std::string& engine, int64_t from_session, int64_t to_session) const;

 private:
  explicit OfflineSite(SiteContext site) : site_(std::move(site)) {}
  SiteContext site_;
  std::vector<std::unique_ptr<MappingEngine>> engines_;
  std::map<std::string, SessionSourceLists> session_sources_;  // by engine
  std::map<std::string, uint64_t> errors_;               // by engine
  // The blocks each session observed (SeenCells, by SeenBlock) with their
  // least audible levels, by engine.
  std::map<std::string, std::map<int64_t, SeenBlocks>> seen_blocks_;
  SeenLevels seen_;  // one frame's, reused (cleared) frame to frame
};

}  // namespace sonomap::mapping
