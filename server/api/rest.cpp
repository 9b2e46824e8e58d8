#include "server/api/rest.h"

#include <boost/json.hpp>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <charconv>
#include <cstdio>
#include <ctime>

#include "common/names.h"
#include "common/pose2.h"
#include "common/version.h"
#include "server/storage/repository.h"

namespace sonomap::api {
namespace {

namespace json = boost::json;

RestResponse Json(int status, const json::value& v) { return {status, "application/json", json::serialize(v) + "\n"}; }
RestResponse Error(int status, const std::string& message) { return Json(status, json::object{{"error", message}}); }

// RFC 3339, UTC, milliseconds (rounded down, also before 1970).
std::string Rfc3339(int64_t unix_ns) {
  int64_t seconds = unix_ns / 1'000'000'000, rest_ns = unix_ns % 1'000'000'000;
  if (rest_ns < 0) {
    rest_ns += 1'000'000'000;
    --seconds;
  }
  const std::time_t s = static_cast<std::time_t>(seconds);
  std::tm tm{};
  gmtime_r(&s, &tm);
  char buf[40];
  const size_t n = std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S", &tm);
  std::snprintf(buf + n, sizeof buf - n, ".%03dZ", static_cast<int>(rest_ns / 1'000'000));
  return buf;
}

json::object SiteJson(const storage::SiteRecord& s) {
  return {{"name", s.name},
          {"map_sha256", s.map_sha256},
          {"resolution", s.resolution},
          {"origin", json::array{s.origin_x, s.origin_y}},
          {"width", s.width},
          {"height", s.height},
          {"created_at", Rfc3339(s.created_at_ns)}};
}

json::object SessionJson(const storage::SessionRecord& s, bool detail) {
  json::object o{{"id", s.id},
                 {"robot", s.robot},
                 {"started_at", Rfc3339(s.started_at_ns)},
                 {"ended_at", s.ended_at_ns ? json::value(Rfc3339(*s.ended_at_ns)) : json::value(nullptr)},
                 {"status", s.status},
                 {"frame_count", s.frame_count}};
  if (detail) {
    o["site"] = s.site;
    o["last_seq"] = s.last_seq;
    o["started_at_unix_ns"] = s.started_at_ns;
  }
  return o;
}

// Splits "/a/b/c?q" into {"a", "b", "c"}; percent-escapes are refused.
std::vector<std::string> Segments(const std::string& target) {
  std::vector<std::string> out;
  const std::string path = target.substr(0, target.find('?'));
  size_t i = 1;
  while (i <= path.size()) {
    const size_t j = path.find('/', i);
    out.push_back(path.substr(i, j == std::string::npos ? std::string::npos : j - i));
    if (j == std::string::npos) break;
    i = j + 1;
  }
  if (!out.empty() && out.back().empty()) out.pop_back();  // trailing slash
  return out;
}

// "a=1&b=2" of a target's query; a key given twice keeps the last.
std::map<std::string, std::string> Query(const std::string& target) {
  std::map<std::string, std::string> out;
  const auto q = target.find('?');
  if (q == std::string::npos) return out;
  std::string rest = target.substr(q + 1);
  size_t i = 0;
  while (i <= rest.size()) {
    const size_t j = std::min(rest.find('&', i), rest.size());
    const std::string pair = rest.substr(i, j - i);
    const auto eq = pair.find('=');
    if (!pair.empty()) out[pair.substr(0, eq)] = eq == std::string::npos ? "" : pair.substr(eq + 1);
    i = j + 1;
  }
  return out;
}

bool ParseNumber(const std::string& text, double& out) {
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), out);
  return ec == std::errc() && end == text.data() + text.size() && std::isfinite(out);
}

}  // namespace

RestApi::RestApi(std::unique_ptr<storage::Database> reader, const Metrics& metrics)
    : db_(std::move(reader)), metrics_(metrics) {}

// The details go to the server's log; a client learns only that storage
// failed (SQL text is no business of a client's, and can leak the schema).
RestResponse RestApi::StorageError(const std::string& what, const Status& status) {
  std::fprintf(stderr, "sonomap-server: %s: %s\n", what.c_str(), status.message().c_str());
  return Error(500, "storage error while reading " + what + " (the server's log has the details)");
}

RestResponse RestApi::Handle(const std::string& method, const std::string& target) {
  if (target.find("..") != std::string::npos || target.find('%') != std::string::npos)
    return Error(400, "bad request target");
  const auto seg = Segments(target);
  if (seg.size() == 1 && seg[0] == "metrics") {
    if (method != "GET") return Error(405, "only GET");
    return {200, "text/plain; version=0.0.4", metrics_.Prometheus()};
  }
  if (seg.size() < 3 || seg[0] != "api" || seg[1] != "v1") return Error(404, "no such resource: " + target);
  if (method != "GET") return Error(405, "only GET is supported on " + target);
  std::lock_guard<std::mutex> lock(mutex_);
  storage::Repository repo(*db_);
  if (seg.size() == 3 && seg[2] == "health") {
    // A read that touches the tables (a corrupt page fails it) and the
    // writer's last transaction: both must be well for "ok".
    std::string problem = storage_check_ ? storage_check_() : "";
    if (problem.empty())
      if (auto sites = repo.ListSites(); !sites.ok()) problem = "reading: " + sites.message();
    if (!problem.empty()) {
      std::fprintf(stderr, "sonomap-server: health: storage: %s\n", problem.c_str());
      return Json(503, json::object{{"status", "storage_failing"}, {"version", kVersion},
                                    {"detail", "the database cannot be read or written; see the server's log"}});
    }
    return Json(200, json::object{{"status", "ok"}, {"version", kVersion}, {"schema_version", db_->schema_version()}});
  }
  if (seg[2] == "sites") {
    if (seg.size() >= 4 && !IsValidName(seg[3]))
      return Error(400, std::string("site: expected ") + kNameRule + ", got \"" + seg[3] + "\"");
    if (seg.size() == 3) {
      auto sites = repo.ListSites();
      if (!sites.ok()) return StorageError("sites", sites.status());
      json::array a;
      for (const auto& s : *sites) a.push_back(SiteJson(s));
      return Json(200, a);
    }
    auto site = repo.FindSite(seg[3]);
    if (!site.ok()) return StorageError("site " + seg[3], site.status());
    if (!*site) return Error(404, "no site \"" + seg[3] + "\"");
    if (seg.size() == 4) return Json(200, SiteJson(**site));
    if (seg.size() == 5 && seg[4] == "sources") {
      const auto query = Query(target);
      for (const auto& [key, value] : query)
        if (key != "method" && key != "min_level_db" && key != "bbox")
          return Error(400, "unknown parameter \"" + key + "\" (method, min_level_db, bbox)");
      const std::string method = query.count("method") ? query.at("method") : "intensity";
      if (method != "intensity") return Error(400, "method: expected intensity, got \"" + method + "\"");
      double min_level = -std::numeric_limits<double>::infinity();
      if (query.count("min_level_db") && !ParseNumber(query.at("min_level_db"), min_level))
        return Error(400, "min_level_db: expected a number, got \"" + query.at("min_level_db") + "\"");
      std::array<double, 4> box = {-std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
                                   std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
      if (query.count("bbox")) {
        std::string text = query.at("bbox");
        size_t k = 0, start = 0;
        for (; k < 4; ++k) {
          const size_t comma = k < 3 ? text.find(',', start) : text.size();
          if (comma == std::string::npos || !ParseNumber(text.substr(start, comma - start), box[k])) break;
          start = comma + 1;
        }
        if (k < 4 || box[0] > box[2] || box[1] > box[3])
          return Error(400, "bbox: expected x0,y0,x1,y1 with x0 <= x1 and y0 <= y1, got \"" + text + "\"");
      }
      const auto sources = sources_ ? sources_((*site)->id, method) : std::nullopt;
      json::array a;
      int rank = 0;
      for (const auto& src : sources.value_or(std::vector<mapping::MapSource>{})) {
        ++rank;
        if (src.level_db && *src.level_db < min_level) continue;
        if (src.x < box[0] || src.x > box[2] || src.y < box[1] || src.y > box[3]) continue;
        json::array sectors;
        for (const auto& t : src.sectors)
          sectors.push_back(json::object{{"from_deg", RadToDeg(t.from)}, {"to_deg", RadToDeg(t.to)},
                                         {"level_db", t.count ? json::value(t.level_db) : json::value(nullptr)},
                                         {"variance", t.count ? json::value(t.variance_db2) : json::value(nullptr)},
                                         {"count", t.count}});
        a.push_back(json::object{{"id", method + "-" + std::to_string(rank)},
                                 {"method", method},
                                 {"x", src.x},
                                 {"y", src.y},
                                 {"level_db", src.level_db ? json::value(*src.level_db) : json::value(nullptr)},
                                 {"direction_deg", src.direction ? json::value(RadToDeg(*src.direction)) : json::value(nullptr)},
                                 {"sectors", std::move(sectors)},
                                 {"confidence", src.confidence}});
      }
      return Json(200, a);
    }
    if (seg.size() == 5 && seg[4] == "sessions") {
      auto sessions = repo.ListSessions(seg[3]);
      if (!sessions.ok()) return StorageError("the sessions of " + seg[3], sessions.status());
      json::array a;
      for (const auto& s : *sessions) a.push_back(SessionJson(s, false));
      return Json(200, a);
    }
  }
  if (seg[2] == "sessions" && seg.size() == 4) {
    int64_t id = 0;
    const auto [end, ec] = std::from_chars(seg[3].data(), seg[3].data() + seg[3].size(), id);
    if (ec != std::errc() || end != seg[3].data() + seg[3].size() || id <= 0)
      return Error(400, "session id: expected a positive integer, got \"" + seg[3] + "\"");
    auto session = repo.GetSession(id);
    if (!session.ok()) return StorageError("session " + seg[3], session.status());
    if (!*session) return Error(404, "no session " + seg[3]);
    return Json(200, SessionJson(**session, true));
  }
  return Error(404, "no such resource: " + target);
}

}  // namespace sonomap::api
