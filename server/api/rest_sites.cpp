// Sites and sessions.
#include "server/api/rest.h"

#include <mutex>

#include "common/names.h"
#include "server/api/rest_util.h"

namespace sonomap::api {

namespace {
// A peer's sites as it last answered them (none before its first answer,
// or when the answer is not a JSON array).
json::array PeerSites(const ShardState& peer) {
  boost::system::error_code ec;
  json::value sites = peer.sites_json.empty() ? json::value(json::array{}) : json::parse(peer.sites_json, ec);
  return !ec && sites.is_array() ? std::move(sites.as_array()) : json::array{};
}
}  // namespace

RestResponse RestApi::ListSites(const RestRequest&, const Captures&, const Query& query) {
  if (auto bad = UnknownKey(query, {"scope"})) return Error(400, *bad);
  const std::string scope = query.count("scope") ? query.at("scope") : "all";
  if (scope != "all" && scope != "local")
    return Error(400, "scope: expected all (every shard's sites) or local (this server's), got \"" + scope + "\"");
  json::array a;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto sites = storage::Repository(*db_).ListSites();
    if (!sites.ok()) return StorageError("sites", sites.status());
    for (const auto& s : *sites) {
      json::object o = SiteJson(s);
      if (!shards_.self.empty()) o["shard"] = shards_.self;
      a.push_back(std::move(o));
    }
  }
  if (scope == "local" || !shards_.peers) return Json(200, a);
  // The other shards' sites as each last answered; a shard that does not
  // answer now keeps its sites listed, marked: they exist, and wait for it.
  for (const ShardState& peer : shards_.peers()) {
    for (const json::value& site : PeerSites(peer)) {
      if (!site.is_object()) continue;
      json::object o = site.as_object();
      o["shard"] = peer.name;
      if (!peer.reachable) o["shard_unreachable"] = peer.error;
      a.push_back(std::move(o));
    }
  }
  return Json(200, a);
}

RestResponse RestApi::ListShards(const RestRequest&, const Captures&, const Query& query) {
  if (auto bad = UnknownKey(query, {})) return Error(400, *bad);
  if (shards_.self.empty()) return Error(404, "this server is not one of several shards (--shard-name and --shard-peers)");
  size_t own_sites = 0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto sites = storage::Repository(*db_).ListSites();
    if (!sites.ok()) return StorageError("sites", sites.status());
    own_sites = sites->size();
  }
  json::array a;
  a.push_back(json::object{{"name", shards_.self}, {"self", true}, {"reachable", true}, {"sites", own_sites}});
  if (shards_.peers)
    for (const ShardState& peer : shards_.peers()) {
      json::object o{{"name", peer.name},
                     {"url", peer.url},
                     {"self", false},
                     {"reachable", peer.reachable},
                     {"sites", PeerSites(peer).size()},
                     {"checked_unix_ms", peer.checked_unix_ms},
                     {"answered_unix_ms", peer.answered_unix_ms}};
      if (!peer.reachable) o["error"] = peer.error;
      a.push_back(std::move(o));
    }
  return Json(200, a);
}

RestApi::SiteOrError RestApi::FindSite(const std::string& name) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto site = storage::Repository(*db_).FindSite(name);
  if (!site.ok()) return {std::nullopt, StorageError("site " + name, site.status())};
  if (!*site) return {std::nullopt, Error(404, "no site \"" + name + "\"")};
  return {**site, {}};
}

RestResponse RestApi::GetSite(const RestRequest&, const Captures& captures, const Query&) {
  auto found = FindSite(captures.at("site"));
  if (!found.site) return found.error;
  json::object o = SiteJson(*found.site);
  std::lock_guard<std::mutex> lock(mutex_);
  auto parameters = storage::Repository(*db_).SiteParameters(found.site->id);
  if (!parameters.ok()) return StorageError("the parameters of " + found.site->name, parameters.status());
  boost::system::error_code ec;
  o["parameters"] = json::parse(*parameters, ec);
  if (ec) o["parameters"] = json::object{};
  return Json(200, o);
}

RestResponse RestApi::ListSessions(const RestRequest&, const Captures& captures, const Query& query) {
  if (auto bad = UnknownKey(query, {})) return Error(400, *bad);
  auto found = FindSite(captures.at("site"));
  if (!found.site) return found.error;
  std::lock_guard<std::mutex> lock(mutex_);
  auto sessions = storage::Repository(*db_).ListSessions(found.site->name);
  if (!sessions.ok()) return StorageError("the sessions of " + found.site->name, sessions.status());
  json::array a;
  for (const auto& s : *sessions) a.push_back(SessionJson(s, false));
  return Json(200, a);
}

RestResponse RestApi::GetSession(const RestRequest&, const Captures& captures, const Query& query) {
  if (auto bad = UnknownKey(query, {"site"})) return Error(400, *bad);
  auto session = FindSession(captures.at("id"), query);
  if (!session.record) return session.error;
  return Json(200, SessionJson(*session.record, true));
}

RestApi::SessionOrError RestApi::FindSession(const std::string& id_text, const Query& query) {
  const auto id = ParseId(id_text);
  if (!id) return {std::nullopt, Error(400, "session id: expected a positive integer, got \"" + id_text + "\"")};
  std::lock_guard<std::mutex> lock(mutex_);
  auto session = storage::Repository(*db_).GetSession(*id);
  if (!session.ok()) return {std::nullopt, StorageError("session " + id_text, session.status())};
  // ?site= is how a proxy in front of several servers routes a session's
  // requests (deploy/shards/): it must be the session's own.
  const auto site = query.find("site");
  if (!*session || (site != query.end() && (*session)->site != site->second))
    return {std::nullopt, Error(404, "no session " + id_text + (site != query.end() ? " on site \"" + site->second + "\"" : ""))};
  return {**session, {}};
}

std::optional<RestResponse> RestApi::CheckEndedSession(storage::Repository& repo, const storage::SiteRecord& site,
                                                       const std::string& field, int64_t id) {
  auto record = repo.GetSession(id);
  if (!record.ok()) return StorageError("session " + std::to_string(id), record.status());
  if (!*record || (*record)->site != site.name)
    return Error(404, field + ": no session " + std::to_string(id) + " on site \"" + site.name + "\"");
  if ((*record)->status == "open")
    return Error(409, field + ": session " + std::to_string(id) + " has not ended: its sources are taken at its end");
  return std::nullopt;
}

}  // namespace sonomap::api
