#include "server/api/rest_util.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <limits>

#include "common/json_text.h"
#include "mapping/engines.h"
#include "mapping/source_fusion.h"

namespace sonomap::api {

RestResponse Json(int status, const json::value& v) { return {status, "application/json", JsonText(v) + "\n", ""}; }
RestResponse Error(int status, const std::string& message) { return Json(status, json::object{{"error", message}}); }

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
                 {"frame_count", s.frame_count},
                 {"archived", s.archived}};
  if (detail) {
    o["site"] = s.site;
    o["last_seq"] = s.last_seq;
    o["started_at_unix_ns"] = s.started_at_ns;
  }
  return o;
}

bool PercentDecode(std::string_view text, bool plus_is_space, std::string& out) {
  out.clear();
  const auto hex = [](char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  };
  for (size_t i = 0; i < text.size(); ++i) {
    if (text[i] == '+' && plus_is_space) {
      out += ' ';
    } else if (text[i] != '%') {
      out += text[i];
    } else {
      if (i + 2 >= text.size()) return false;
      const int hi = hex(text[i + 1]), lo = hex(text[i + 2]);
      if (hi < 0 || lo < 0) return false;
      const char c = static_cast<char>(hi * 16 + lo);
      if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) return false;
      out += c;
      i += 2;
    }
  }
  return true;
}

std::optional<std::vector<std::string>> Segments(const std::string& target) {
  std::vector<std::string> out;
  const std::string path = target.substr(0, target.find('?'));
  size_t i = 1;
  while (i <= path.size()) {
    const size_t j = path.find('/', i);
    std::string segment;
    if (!PercentDecode(std::string_view(path).substr(i, j == std::string::npos ? std::string::npos : j - i), false, segment))
      return std::nullopt;
    out.push_back(std::move(segment));
    if (j == std::string::npos) break;
    i = j + 1;
  }
  if (!out.empty() && out.back().empty()) out.pop_back();  // trailing slash
  return out;
}

std::map<std::string, std::string> ParseQuery(const std::string& target, std::string& twice, std::string& bad) {
  std::map<std::string, std::string> out;
  const auto q = target.find('?');
  if (q == std::string::npos) return out;
  std::string rest = target.substr(q + 1);
  size_t i = 0;
  while (i <= rest.size()) {
    const size_t j = std::min(rest.find('&', i), rest.size());
    const std::string pair = rest.substr(i, j - i);
    const auto eq = pair.find('=');
    if (!pair.empty()) {
      std::string key, value;
      if (!PercentDecode(std::string_view(pair).substr(0, eq), true, key) ||
          !PercentDecode(eq == std::string::npos ? std::string_view() : std::string_view(pair).substr(eq + 1), true, value)) {
        if (bad.empty()) bad = pair;
      } else {
        if (out.count(key) && twice.empty()) twice = key;
        out[key] = std::move(value);
      }
    }
    i = j + 1;
  }
  return out;
}

bool ParseNumber(const std::string& text, double& out) {
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), out);
  return ec == std::errc() && end == text.data() + text.size() && std::isfinite(out);
}


std::optional<int64_t> ParseId(const std::string& text) {
  int64_t id = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), id);
  if (ec != std::errc() || end != text.data() + text.size() || id <= 0) return std::nullopt;
  return id;
}

bool ParseBbox(const std::map<std::string, std::string>& query, std::array<double, 4>& box) {
  box = {-std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
         std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
  if (!query.count("bbox")) return true;
  const std::string& text = query.at("bbox");
  size_t k = 0, start = 0;
  for (; k < 4; ++k) {
    const size_t comma = k < 3 ? text.find(',', start) : text.size();
    if (comma == std::string::npos || !ParseNumber(text.substr(start, comma - start), box[k])) break;
    start = comma + 1;
  }
  return k == 4 && box[0] <= box[2] && box[1] <= box[3];
}
std::string BboxError(const std::map<std::string, std::string>& query) {
  return "bbox: expected x0,y0,x1,y1 with x0 <= x1 and y0 <= y1, got \"" + query.at("bbox") + "\"";
}

std::optional<std::string> UnknownKey(const std::map<std::string, std::string>& query, std::initializer_list<const char*> allowed) {
  for (const auto& [key, value] : query) {
    bool ok = false;
    for (const char* a : allowed) ok = ok || key == a;
    if (!ok) {
      std::string list;
      for (const char* a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
      return "unknown parameter \"" + key + "\" (" + (list.empty() ? "none are taken" : list) + ")";
    }
  }
  return std::nullopt;
}

bool Match(const std::vector<std::string>& path, const char* pattern, std::map<std::string, std::string>& captures) {
  const auto want = *Segments(pattern);  // patterns hold no escapes
  if (want.size() != path.size()) return false;
  captures.clear();
  for (size_t i = 0; i < want.size(); ++i) {
    const std::string& w = want[i];
    if (w.size() > 2 && w.front() == '{') {
      const auto close = w.find('}');
      const std::string name = w.substr(1, close - 1), suffix = w.substr(close + 1);
      if (!suffix.empty()) {
        if (path[i].size() <= suffix.size() || path[i].compare(path[i].size() - suffix.size(), std::string::npos, suffix) != 0)
          return false;
        captures[name] = path[i].substr(0, path[i].size() - suffix.size());
      } else {
        if (path[i].empty()) return false;
        captures[name] = path[i];
      }
    } else if (w != path[i]) {
      return false;
    }
  }
  return true;
}

std::string MethodOf(const std::map<std::string, std::string>& query) {
  const auto it = query.find("method");
  return it == query.end() ? mapping::kFusedMethod : it->second;
}

bool IsEngine(const std::string& name) { return mapping::FindEngine(name) != nullptr; }
bool IsMethod(const std::string& name) { return name == mapping::kFusedMethod || IsEngine(name); }
std::string MethodList() { return std::string(mapping::kFusedMethod) + ", " + mapping::EngineNameList(); }

std::optional<std::string> ParseMinConfidence(const std::map<std::string, std::string>& query, const std::string& method,
                                              double& min_confidence) {
  min_confidence = mapping::DefaultMinConfidence(method);
  const auto it = query.find("min_confidence");
  if (it != query.end() && (!ParseNumber(it->second, min_confidence) || !(min_confidence >= 0) || !(min_confidence <= 1)))
    return "min_confidence: expected a number in [0, 1], got \"" + it->second + "\"";
  return std::nullopt;
}

}  // namespace sonomap::api
