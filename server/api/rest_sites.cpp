// Sites and sessions.
#include "server/api/rest.h"

#include <mutex>

#include "common/names.h"
#include "server/api/rest_util.h"

namespace sonomap::api {

RestResponse RestApi::ListSites(const RestRequest&, const Captures&, const Query&) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto sites = storage::Repository(*db_).ListSites();
  if (!sites.ok()) return StorageError("sites", sites.status());
  json::array a;
  for (const auto& s : *sites) a.push_back(SiteJson(s));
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

RestResponse RestApi::GetSession(const RestRequest&, const Captures& captures, const Query&) {
  const auto id = ParseId(captures.at("id"));
  if (!id) return Error(400, "session id: expected a positive integer, got \"" + captures.at("id") + "\"");
  std::lock_guard<std::mutex> lock(mutex_);
  auto session = storage::Repository(*db_).GetSession(*id);
  if (!session.ok()) return StorageError("session " + captures.at("id"), session.status());
  if (!*session) return Error(404, "no session " + captures.at("id"));
  return Json(200, SessionJson(**session, true));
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
