#include "mapping/map_source_json.h"

#include <algorithm>
#include <cmath>

#include "common/json_text.h"
#include "common/pose2.h"

namespace sonomap::mapping {
namespace json = boost::json;

namespace {
// Numbers rounded for people, to what they resolve: positions to the
// millimetre, levels to 0.01 dB, angles to 0.1 degree, probabilities and
// shares to 1e-4 (a cell of the finest map is 1 cm, a level's error is tenths
// of a dB, a sector's width some tens of degrees).
json::value Share(double v) { return JsonRounded(v, 1e4); }
json::value OptionalDb(const std::optional<double>& v) { return v ? json::value(JsonDecibels(*v)) : json::value(nullptr); }

Result<double> Number(const json::object& o, const char* key, const std::string& where) {
  const auto* v = o.if_contains(key);
  if (!v || !v->is_number()) return Status::Error(where + "." + key + ": expected a number");
  return v->to_number<double>();
}
}  // namespace

// Divided by a power of ten, not multiplied by a step: the nearest double to
// the decimal, which JsonText writes in its few digits ("0.99", not
// "0.9900000000000001").
double JsonRounded(double v, double per_unit) { return std::round(v * per_unit) / per_unit; }
double JsonMetres(double m) { return JsonRounded(m, 1e3); }
double JsonDecibels(double db) { return JsonRounded(db, 1e2); }

double JsonDegrees(double rad) {
  const double deg = JsonRounded(std::fmod(std::fmod(RadToDeg(rad), 360.0) + 360.0, 360.0), 10);
  return deg >= 360.0 ? 0.0 : deg;
}

json::object SourceToJson(const MapSource& source) {
  json::array sectors;
  for (const auto& t : source.sectors) {
    // A sector runs from its start, in [0, 360), to start + width: the last
    // of six ends at 360, not at 0.
    const double from = JsonDegrees(t.from);
    sectors.push_back(json::object{{"from_deg", from},
                                   {"to_deg", JsonRounded(from + RadToDeg(t.to - t.from), 10)},
                                   {"level_db", t.count ? json::value(JsonDecibels(t.level_db)) : json::value(nullptr)},
                                   {"variance", t.count ? JsonRounded(t.variance_db2, 1e4) : json::value(nullptr)},
                                   {"count", t.count}});
  }
  json::object out{{"x", JsonMetres(source.x)},
                   {"y", JsonMetres(source.y)},
                   {"level_db", OptionalDb(source.level_db)},
                   {"direction_deg", source.direction ? json::value(JsonDegrees(*source.direction)) : json::value(nullptr)},
                   {"sectors", std::move(sectors)},
                   {"confidence", Share(source.confidence)}};
  // What a level means: dB SPL re 1 m in the band the scans integrated.
  if (source.level_db) {
    out["level_unit"] = LevelUnit(source.level_band);
    if (source.level_band)
      out["level_band"] = json::object{{"min_hz", JsonRounded(source.level_band->min_hz, 10)},
                                       {"max_hz", JsonRounded(source.level_band->max_hz, 10)},
                                       {"mixed", source.level_band->mixed}};
  }
  // The probability engines' fields, present only where an engine gives them.
  if (source.probability) out["probability"] = Share(*source.probability);
  if (source.cluster_size) out["cluster_size"] = *source.cluster_size;
  if (source.on_wall) out["on_wall"] = *source.on_wall;
  if (source.rays) out["rays"] = *source.rays;
  if (source.heard_share) out["heard_share"] = Share(*source.heard_share);
  // The fused sources' fields.
  if (source.uncertainty_m) out["uncertainty_m"] = JsonMetres(*source.uncertainty_m);
  if (!source.placement.empty()) out["placement"] = source.placement;
  if (!source.engines.empty()) {
    json::array engines;
    for (const auto& e : source.engines) engines.push_back(json::value(e));
    out["engines"] = std::move(engines);
  }
  return out;
}

std::string SourcesToJson(const std::vector<MapSource>& sources) {
  json::array a;
  for (const auto& s : sources) a.push_back(SourceToJson(s));
  return JsonText(a);
}

Result<std::vector<MapSource>> SourcesFromJson(std::string_view text) {
  boost::system::error_code ec;
  const json::value parsed = json::parse(text, ec);
  if (ec || !parsed.is_array()) return Status::Error("sources: expected a JSON array");
  std::vector<MapSource> out;
  for (size_t i = 0; i < parsed.as_array().size(); ++i) {
    const std::string where = "sources[" + std::to_string(i) + "]";
    const auto* o = parsed.as_array()[i].if_object();
    if (!o) return Status::Error(where + ": expected an object");
    MapSource s;
    auto x = Number(*o, "x", where), y = Number(*o, "y", where), c = Number(*o, "confidence", where);
    if (!x.ok()) return x.status();
    if (!y.ok()) return y.status();
    if (!c.ok()) return c.status();
    s.x = *x;
    s.y = *y;
    s.confidence = *c;
    if (const auto* v = o->if_contains("level_db"); v && v->is_number()) s.level_db = v->to_number<double>();
    if (const auto* v = o->if_contains("direction_deg"); v && v->is_number()) s.direction = DegToRad(v->to_number<double>());
    if (const auto* v = o->if_contains("level_band"); v && v->is_object()) {
      const auto& band = v->as_object();
      auto low = Number(band, "min_hz", where + ".level_band"), high = Number(band, "max_hz", where + ".level_band");
      if (!low.ok()) return low.status();
      if (!high.ok()) return high.status();
      const auto* mixed = band.if_contains("mixed");
      s.level_band = LevelBand{*low, *high, mixed && mixed->is_bool() && mixed->as_bool()};
    }
    if (const auto* v = o->if_contains("probability"); v && v->is_number()) s.probability = v->to_number<double>();
    if (const auto* v = o->if_contains("cluster_size"); v && v->is_number()) s.cluster_size = v->to_number<uint32_t>();
    if (const auto* v = o->if_contains("on_wall"); v && v->is_bool()) s.on_wall = v->as_bool();
    if (const auto* v = o->if_contains("rays"); v && v->is_number()) s.rays = v->to_number<uint32_t>();
    if (const auto* v = o->if_contains("heard_share"); v && v->is_number()) s.heard_share = v->to_number<double>();
    if (const auto* v = o->if_contains("uncertainty_m"); v && v->is_number()) s.uncertainty_m = v->to_number<double>();
    if (const auto* v = o->if_contains("placement"); v && v->is_string()) s.placement = std::string(v->as_string());
    if (const auto* v = o->if_contains("engines"); v && v->is_array())
      for (const auto& e : v->as_array())
        if (e.is_string()) s.engines.emplace_back(e.as_string());
    const auto* sectors = o->if_contains("sectors");
    if (sectors && sectors->is_array())
      for (const auto& tv : sectors->as_array()) {
        const auto* t = tv.if_object();
        if (!t) return Status::Error(where + ".sectors: expected objects");
        auto from = Number(*t, "from_deg", where), to = Number(*t, "to_deg", where), count = Number(*t, "count", where);
        if (!from.ok()) return from.status();
        if (!to.ok()) return to.status();
        if (!count.ok()) return count.status();
        MapSource::Sector sector{DegToRad(*from), DegToRad(*to), 0, 0, static_cast<uint32_t>(*count)};
        if (const auto* v = t->if_contains("level_db"); v && v->is_number()) sector.level_db = v->to_number<double>();
        if (const auto* v = t->if_contains("variance"); v && v->is_number()) sector.variance_db2 = v->to_number<double>();
        s.sectors.push_back(sector);
      }
    out.push_back(std::move(s));
  }
  return out;
}

std::pair<int64_t, int64_t> SessionsThatHeard(const MapSource& source, const SessionSourceLists& sessions, int64_t up_to) {
  std::pair<int64_t, int64_t> heard{0, 0};
  for (const auto& [id, list] : sessions) {
    if (id > up_to) break;
    const bool has = std::any_of(list.begin(), list.end(),
                                 [&](const auto& o) { return std::hypot(o.x - source.x, o.y - source.y) <= kSameSourceM; });
    if (!has) continue;
    if (!heard.first) heard.first = id;
    heard.second = id;
  }
  return heard;
}

boost::json::object ListedSourceJson(const MapSource& source, const std::string& method, int rank,
                                     std::pair<int64_t, int64_t> sessions) {
  boost::json::object out{{"id", method + "-" + std::to_string(rank)}, {"method", method}};
  for (auto& [k, v] : SourceToJson(source)) out[k] = v;
  out["first_session"] = sessions.first ? boost::json::value(sessions.first) : boost::json::value(nullptr);
  out["last_session"] = sessions.second ? boost::json::value(sessions.second) : boost::json::value(nullptr);
  return out;
}

}  // namespace sonomap::mapping
