#include "mapping/offline_site.h"

#include <algorithm>
#include <limits>

#include "mapping/engines.h"
#include "mapping/source_changes.h"
#include "mapping/source_fusion.h"

namespace sonomap::mapping {

Result<std::unique_ptr<OfflineSite>> OfflineSite::Create(SiteContext site, const std::vector<std::string>& engines) {
  for (const auto& name : engines)
    if (!FindEngine(name))
      return Status::Error("engine \"" + name + "\": expected one of " + EngineNameList());
  SONOMAP_RETURN_IF_ERROR(ValidateEngineParameters(site.parameters.empty() ? "{}" : site.parameters));
  std::unique_ptr<OfflineSite> offline(new OfflineSite(std::move(site)));
  std::vector<std::string> problems;
  offline->engines_ = MakeEngines(offline->site_, &problems, engines);
  if (!problems.empty()) return Status::Error(problems.front());
  return offline;
}

void OfflineSite::AddFrame(const FrameOrigin& origin, const sensor::Frame& frame) {
  const int block = SeenBlockCells(site_.prior_map.resolution());
  for (auto& engine : engines_) {
    ChangeSet changed;
    if (!engine->AddFrame(origin, frame, changed).ok()) ++errors_[engine->name()];
    // As the feed does: what the frame let the robot observe, whatever the engine made of it.
    seen_.Clear();
    engine->SeenCells(origin, frame, seen_);
    auto& blocks = seen_blocks_[engine->name()][origin.session_id];
    for (const auto& [key, level] : seen_.levels()) KeepLeast(blocks, SeenBlock(key, block).Pack(), level);
  }
}

void OfflineSite::EndSession(int64_t session_id) {
  for (auto& engine : engines_) {
    ChangeSet changed;
    if (!engine->EndSession(session_id, changed).ok()) ++errors_[engine->name()];
    // Kept in their stored form, as the feed keeps them (JSON, directions in
    // degrees), so that they read back exactly as REST reads them.
    auto stored = SourcesFromJson(SourcesToJson(engine->SessionSources(session_id)));
    if (!stored.ok()) {
      ++errors_[engine->name()];
      continue;
    }
    session_sources_[engine->name()].emplace_back(session_id, std::move(stored).value());
  }
  // The fused answer of the session: its engines' lists fused; it observed
  // what any of its engines observed.
  std::vector<EngineSources> lists;
  for (const auto& [engine, sessions] : session_sources_)
    if (engine != kFusedMethod && !sessions.empty() && sessions.back().first == session_id) {
      const MappingEngine* e = Find(engine);
      lists.push_back({engine, sessions.back().second, e == nullptr || e->Note().empty()});
    }
  auto fused = SourcesFromJson(SourcesToJson(FuseSources(lists, site_.prior_map)));
  if (fused.ok()) session_sources_[kFusedMethod].emplace_back(session_id, std::move(fused).value());
  auto& union_blocks = seen_blocks_[kFusedMethod][session_id];
  for (const auto& [engine, sessions] : seen_blocks_)
    if (engine != kFusedMethod)
      if (const auto blocks = sessions.find(session_id); blocks != sessions.end())
        for (const auto& [block, level] : blocks->second) KeepLeast(union_blocks, block, level);
}

std::vector<MapSource> OfflineSite::FusedSources() const {
  std::vector<EngineSources> lists;
  for (const auto& e : engines_) lists.push_back({e->name(), e->MapSources(), e->Note().empty()});
  return FuseSources(lists, site_.prior_map);
}

const MappingEngine* OfflineSite::Find(const std::string& engine) const {
  for (const auto& e : engines_)
    if (e->name() == engine) return e.get();
  return nullptr;
}

uint64_t OfflineSite::Errors(const std::string& engine) const {
  const auto it = errors_.find(engine);
  return it == errors_.end() ? 0 : it->second;
}

std::vector<boost::json::object> OfflineSite::ListedSources(const std::string& engine, std::optional<int64_t> session,
                                                            std::optional<double> min_confidence) const {
  std::vector<boost::json::object> out;
  const MappingEngine* e = Find(engine);
  const bool fused = engine == kFusedMethod;
  if (!e && !fused) return out;
  const auto it = session_sources_.find(engine);
  static const SessionSourceLists kNone;
  const SessionSourceLists& sessions = it == session_sources_.end() ? kNone : it->second;
  std::vector<MapSource> listed;
  if (!session) {
    listed = fused ? FusedSources() : e->MapSources();
  } else {
    const auto at = std::find_if(sessions.begin(), sessions.end(), [&](const auto& s) { return s.first == *session; });
    if (at == sessions.end()) return out;
    listed = at->second;
  }
  const double floor = min_confidence.value_or(DefaultMinConfidence(engine));
  int rank = 0;
  for (const auto& s : listed)
    if (s.confidence >= floor)
      out.push_back(ListedSourceJson(s, engine, ++rank,
                                     SessionsThatHeard(s, sessions, session.value_or(std::numeric_limits<int64_t>::max()))));
  return out;
}

Result<boost::json::object> OfflineSite::Changes(const std::string& engine, int64_t from_session, int64_t to_session) const {
  const auto lists = session_sources_.find(engine);
  if (lists == session_sources_.end()) return Status::Error("engine \"" + engine + "\": not run here");
  const std::vector<MapSource>* ends[2] = {nullptr, nullptr};
  const int64_t ids[2] = {from_session, to_session};
  for (int k = 0; k < 2; ++k) {
    for (const auto& [id, sources] : lists->second)
      if (id == ids[k]) ends[k] = &sources;
    if (!ends[k]) return Status::Error("session " + std::to_string(ids[k]) + " has not ended here");
  }
  static const SeenBlocks kNone;
  const SeenBlocks* seen[2] = {&kNone, &kNone};  // each session's blocks
  for (int k = 0; k < 2; ++k)
    if (const auto by_engine = seen_blocks_.find(engine); by_engine != seen_blocks_.end())
      if (const auto blocks = by_engine->second.find(ids[k]); blocks != by_engine->second.end()) seen[k] = &blocks->second;
  const OccupancyGrid& grid = site_.prior_map;
  ChangeThresholds thresholds;
  thresholds.min_confidence = DefaultMinConfidence(engine);
  const auto changes =
      CompareSources(*ends[0], *ends[1], PlaceLevelIn(*seen[0], grid.origin().x(), grid.origin().y(), grid.resolution()),
                     PlaceLevelIn(*seen[1], grid.origin().x(), grid.origin().y(), grid.resolution()), thresholds);
  return ChangesJson(site_.site, engine, from_session, to_session, thresholds,
                     SeenBlockCells(grid.resolution()) * grid.resolution(), changes);
}

}  // namespace sonomap::mapping
