#include "mapping/offline_site.h"

#include <algorithm>
#include <limits>

#include "mapping/engines.h"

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
  for (auto& engine : engines_) {
    ChangeSet changed;
    if (!engine->AddFrame(origin, frame, changed).ok()) ++errors_[engine->name()];
  }
}

void OfflineSite::EndSession(int64_t session_id) {
  for (auto& engine : engines_) {
    ChangeSet changed;
    if (!engine->EndSession(session_id, changed).ok()) ++errors_[engine->name()];
    session_sources_[engine->name()].emplace_back(session_id, engine->SessionSources(session_id));
  }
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

std::vector<boost::json::object> OfflineSite::ListedSources(const std::string& engine) const {
  std::vector<boost::json::object> out;
  const MappingEngine* e = Find(engine);
  if (!e) return out;
  const auto it = session_sources_.find(engine);
  static const SessionSourceLists kNone;
  const SessionSourceLists& sessions = it == session_sources_.end() ? kNone : it->second;
  int rank = 0;
  for (const auto& s : e->MapSources())
    out.push_back(ListedSourceJson(s, engine, ++rank, SessionsThatHeard(s, sessions, std::numeric_limits<int64_t>::max())));
  return out;
}

}  // namespace sonomap::mapping
