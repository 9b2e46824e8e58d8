#include "mapping/layer_render.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <optional>

#include "common/map_io.h"
#include "mapping/colour_policy.h"

namespace sonomap::mapping {

bool IsRaysShown(const std::string& rays_shown) {
  return rays_shown == "none" || rays_shown == "accepted" || rays_shown == "rejected" || rays_shown == "all";
}

Result<std::string> RenderLayerPng(const OccupancyGrid& grid, const std::string& site, LayerGrid layer,
                                   const std::vector<MapSource>& sources, const std::vector<MapRay>& rays,
                                   const std::string& rays_shown, const std::string& last_session,
                                   const std::string& empty_reason) {
  if (!IsRaysShown(rays_shown))
    return Status::Error("rays: expected none, accepted, rejected or all, got \"" + rays_shown + "\"");
  MapLayer colours;
  colours.values = std::move(layer.values);
  colours.unit = layer.unit;
  colours.note = empty_reason;
  const ColourRange range = LayerColourRange(layer.unit, colours.values);
  colours.low = range.low;
  colours.high = range.high;
  std::vector<MapMarker> markers;
  int rank = 0;
  for (const auto& s : sources) {
    char label[64];
    if (s.level_db) std::snprintf(label, sizeof label, "%d: %.0f dB", ++rank, *s.level_db);
    else std::snprintf(label, sizeof label, "%d: p %.2f%s", ++rank, s.probability.value_or(0), s.on_wall.value_or(true) ? "" : " off-wall");
    MapMarker m(label, {s.x, s.y});
    m.direction = s.direction;
    double top = -std::numeric_limits<double>::infinity();
    for (const auto& t : s.sectors) {
      m.rose.push_back({t.from, t.to, t.count ? std::optional<double>(t.level_db) : std::nullopt});
      if (t.count) top = std::max(top, t.level_db);
    }
    m.rose_top_db = std::isfinite(top) ? top : 0;
    m.rose_floor_db = m.rose_top_db - kRoseRangeDb;
    markers.push_back(std::move(m));
  }
  // The rays asked for, coloured by why they were rejected; at most 3000
  // (evenly taken, said in the legend), or the picture is only rays.
  std::vector<MapSegment> segments;
  std::vector<std::pair<std::string, std::array<uint8_t, 3>>> legend;
  if (rays_shown != "none") {
    static const std::vector<std::pair<std::string, std::array<uint8_t, 3>>> kColours = {
        // None of them a hue of the colour map under them (viridis: violet,
        // blue, teal, green, yellow).
        {"accepted", {20, 20, 20}},          {"wall_occlusion", {240, 120, 0}}, {"near_wall", {225, 25, 25}},
        {"reflection", {220, 40, 200}},      {"off_wall_source", {140, 80, 40}}, {"occluded_source", {255, 150, 200}}};
    std::vector<const MapRay*> shown;
    for (const auto& r : rays) {
      const bool accepted = r.rejection == "accepted";
      if (rays_shown == "all" || (rays_shown == "accepted") == accepted) shown.push_back(&r);
    }
    const size_t step = std::max<size_t>(1, (shown.size() + 2999) / 3000);
    std::map<std::string, size_t> counts;
    for (size_t i = 0; i < shown.size(); ++i) {
      const auto& r = *shown[i];
      ++counts[r.rejection];
      if (i % step) continue;
      const auto colour = std::find_if(kColours.begin(), kColours.end(), [&](const auto& c) { return c.first == r.rejection; });
      const double length = r.hit_range_m.value_or(3.0);
      segments.push_back({{r.x, r.y}, {r.x + length * std::cos(r.azimuth), r.y + length * std::sin(r.azimuth)},
                          colour == kColours.end() ? std::array<uint8_t, 3>{0, 0, 0} : colour->second});
    }
    for (const auto& [name, rgb] : kColours)
      if (counts.count(name)) legend.push_back({name + " " + std::to_string(counts[name]), rgb});
    if (step > 1) legend.push_back({"(1 in " + std::to_string(step) + " drawn)", {0, 0, 0}});
  }
  const std::string title = site + " - " + layer.description + (last_session.empty() ? "" : " - after " + last_session);
  return RenderMapPng(grid, title, &colours, {}, markers, segments, legend);
}

}  // namespace sonomap::mapping
