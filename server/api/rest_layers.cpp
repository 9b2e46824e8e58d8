// Map layers (JSON, protobuf, PNG) and the ray tracers' rays.
#include "server/api/rest.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <mutex>

#include "mapping/colour_policy.h"
#include "mapping/engines.h"
#include "mapping/layer_render.h"
#include "mapping/map_source_json.h"
#include "proto/sonomap/v1/map.pb.h"
#include "server/api/rest_util.h"

namespace sonomap::api {

std::optional<RestResponse> RestApi::ReadLayer(const storage::SiteRecord& site, const std::string& engine,
                                               const std::string& sector, mapping::LayerGrid& out,
                                               std::string& resolved) {
  if (!IsEngine(engine)) return Error(404, "no layer \"" + engine + "\" (layers: " + mapping::EngineNameList() + ")");
  if (!maps_.query) return Error(404, "this server keeps no maps");
  // The feed thread fills it; a late answer lands in the shared holder.
  struct Holder {
    std::mutex mutex;
    std::optional<Result<mapping::LayerGrid>> layer;
    std::string name;
    bool engine_found = false;
  };
  auto holder = std::make_shared<Holder>();
  // No name: the engine's first layer (intensity's "max", raytrace's "probability").
  const bool answered = maps_.query(site.id, engine, [holder, sector](const mapping::MappingEngine* e) {
    std::lock_guard<std::mutex> lock(holder->mutex);
    holder->engine_found = e != nullptr;
    if (!e) return;
    const auto names = e->LayerNames();
    holder->name = sector.empty() && !names.empty() ? names.front() : sector;
    holder->layer = e->Layer(holder->name);
  });
  std::lock_guard<std::mutex> lock(holder->mutex);
  if (!answered) return Error(503, "the maps are busy (a rebuild is running); try again shortly");
  if (!holder->engine_found) return Error(404, "site \"" + site.name + "\" has no " + engine + " map");
  if (!holder->layer->ok()) return Error(400, holder->layer->message());
  out = std::move(*holder->layer).value();
  resolved = holder->name;
  return std::nullopt;
}

RestResponse RestApi::LayerRaw(const RestRequest& request, const Captures& captures, const Query& query) {
  if (auto bad = UnknownKey(query, {"sector", "format", "bbox"})) return Error(400, *bad);
  auto found = FindSite(captures.at("site"));
  if (!found.site) return found.error;
  const storage::SiteRecord& site = *found.site;
  // The cells whose centres lie in bbox: columns x0..x1, rows y0..y1.
  std::array<double, 4> box;
  if (!ParseBbox(query, box)) return Error(400, BboxError(query));
  const auto first_cell = [&](double v, double origin, int64_t n) {
    return std::clamp<double>(std::ceil((v - origin) / site.resolution - 0.5), 0, static_cast<double>(n));
  };
  const auto last_cell = [&](double v, double origin, int64_t n) {
    return std::clamp<double>(std::floor((v - origin) / site.resolution - 0.5), -1, static_cast<double>(n - 1));
  };
  const auto x0 = static_cast<int64_t>(first_cell(box[0], site.origin_x, site.width));
  const auto x1 = static_cast<int64_t>(last_cell(box[2], site.origin_x, site.width));
  const auto y0 = static_cast<int64_t>(first_cell(box[1], site.origin_y, site.height));
  const auto y1 = static_cast<int64_t>(last_cell(box[3], site.origin_y, site.height));
  const int64_t width = std::max<int64_t>(0, x1 - x0 + 1), height = std::max<int64_t>(0, y1 - y0 + 1);
  char extent[160];
  std::snprintf(extent, sizeof extent, "the map spans x %.3f..%.3f, y %.3f..%.3f m", site.origin_x,
                site.origin_x + site.width * site.resolution, site.origin_y, site.origin_y + site.height * site.resolution);
  if (width == 0 || height == 0) return Error(400, "bbox: holds no cell of the map (" + std::string(extent) + ")");
  if (static_cast<size_t>(width * height) > max_layer_cells_)
    return Error(413, "the answer would hold " + std::to_string(width * height) + " cells (at most " +
                          std::to_string(max_layer_cells_) + "): ask for a part with bbox=x0,y0,x1,y1 (" + extent + ")");
  std::string format = query.count("format") ? query.at("format") : "";
  if (format.empty()) format = request.accept.find("application/x-protobuf") != std::string::npos ? "protobuf" : "json";
  if (format != "json" && format != "protobuf")
    return Error(400, "format: expected json or protobuf, got \"" + format + "\"");
  std::string sector;
  mapping::LayerGrid layer;
  if (auto refused = ReadLayer(site, captures.at("layer"), query.count("sector") ? query.at("sector") : "", layer, sector))
    return *refused;
  std::vector<float> part;
  if (width == site.width && height == site.height) {
    part = std::move(layer.values);
  } else {
    part.reserve(static_cast<size_t>(width * height));
    for (int64_t y = y0; y <= y1; ++y)
      part.insert(part.end(), layer.values.begin() + y * site.width + x0, layer.values.begin() + y * site.width + x1 + 1);
  }
  const double origin_x = site.origin_x + static_cast<double>(x0) * site.resolution;
  const double origin_y = site.origin_y + static_cast<double>(y0) * site.resolution;
  if (format == "protobuf") {
    v1::MapLayer proto;
    proto.set_site(site.name);
    proto.set_engine(captures.at("layer"));
    proto.set_layer(sector);
    proto.set_resolution(site.resolution);
    proto.mutable_origin()->set_x(origin_x);
    proto.mutable_origin()->set_y(origin_y);
    proto.set_width(static_cast<uint32_t>(width));
    proto.set_height(static_cast<uint32_t>(height));
    proto.mutable_values()->Add(part.begin(), part.end());
    proto.set_unit(layer.unit);
    proto.set_description(layer.description);
    proto.set_colour_range_db(mapping::LayerColourRangeDb(layer.unit));
    proto.set_rose_range_db(mapping::kRoseRangeDb);
    return {200, "application/x-protobuf", proto.SerializeAsString(), ""};
  }
  json::array values;
  values.reserve(part.size());
  // To 1e-4 (of a dB, a probability, a count): a float printed as a double
  // would show its binary tail (43.12345504760742).
  for (float v : part) values.push_back(std::isfinite(v) ? json::value(mapping::JsonRounded(v, 1e4)) : json::value(nullptr));
  return Json(200, json::object{{"site", site.name},
                                {"engine", captures.at("layer")},
                                {"layer", sector},
                                {"description", layer.description},
                                {"unit", layer.unit},
                                {"colour_range_db", mapping::LayerColourRangeDb(layer.unit)},
                                {"rose_range_db", mapping::kRoseRangeDb},
                                {"resolution", site.resolution},
                                {"origin", json::array{origin_x, origin_y}},
                                {"width", width},
                                {"height", height},
                                {"offset_cells", json::array{x0, y0}},
                                {"values", std::move(values)}});
}

RestResponse RestApi::LayerPng(const RestRequest&, const Captures& captures, const Query& query) {
  if (auto bad = UnknownKey(query, {"sector", "rays"})) return Error(400, *bad);
  auto found = FindSite(captures.at("site"));
  if (!found.site) return found.error;
  const storage::SiteRecord& site = *found.site;
  const std::string engine = captures.at("layer");
  const std::string rays_shown = query.count("rays") ? query.at("rays") : "none";
  if (!mapping::IsRaysShown(rays_shown))
    return Error(400, "rays: expected none, accepted, rejected or all, got \"" + rays_shown + "\"");
  std::string sector;
  mapping::LayerGrid layer;
  if (auto refused = ReadLayer(site, engine, query.count("sector") ? query.at("sector") : "", layer, sector))
    return *refused;
  std::optional<OccupancyGrid> grid;
  std::string last_session;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    storage::Repository repo(*db_);
    auto stored = repo.SiteGrid(site.id);
    if (!stored.ok()) return StorageError("the map of " + site.name, stored.status());
    grid = std::move(stored).value();
    auto sessions = repo.ListSessions(site.name);
    if (!sessions.ok()) return StorageError("the sessions of " + site.name, sessions.status());
    if (!sessions->empty())
      last_session = "session " + std::to_string(sessions->back().id) + " (" + sessions->back().robot + ", " +
                     sessions->back().status + ")";
  }
  const auto published = maps_.sources ? maps_.sources(site.id, engine) : std::nullopt;
  // An engine without input has no map to draw: answered as /sources answers.
  if (published && !published->note.empty() && published->sources.empty()) return Error(404, published->note);
  // The rays asked for, and why there is no source when there is none.
  struct Asked {
    std::mutex mutex;
    std::vector<mapping::MapRay> rays;
    std::string empty_reason;
  };
  auto asked = std::make_shared<Asked>();
  const bool no_sources = !published || published->sources.empty();
  if (rays_shown != "none" || no_sources) {
    const bool answered = maps_.query && maps_.query(site.id, engine, [asked, rays_shown, no_sources](const mapping::MappingEngine* e) {
      std::lock_guard<std::mutex> lock(asked->mutex);
      if (!e) return;
      if (rays_shown != "none") asked->rays = e->Rays(std::nullopt);
      if (no_sources) asked->empty_reason = e->EmptyReason();
    });
    // Without the rays asked for, a busy feed costs only the reason's line.
    if (!answered && rays_shown != "none") return Error(503, "the maps are busy (a rebuild is running); try again shortly");
  }
  std::lock_guard<std::mutex> lock(asked->mutex);  // a late answer has finished writing
  auto png = mapping::RenderLayerPng(*grid, site.name, std::move(layer), published ? published->sources : std::vector<mapping::MapSource>{},
                                     asked->rays, rays_shown, last_session, asked->empty_reason);
  if (!png.ok()) return Error(500, "cannot render the map: " + png.message());
  return {200, "image/png", std::move(png).value(), ""};
}

RestResponse RestApi::Rays(const RestRequest&, const Captures& captures, const Query& query) {
  if (auto bad = UnknownKey(query, {"method", "session"})) return Error(400, *bad);
  auto found = FindSite(captures.at("site"));
  if (!found.site) return found.error;
  const std::string method = query.count("method") ? query.at("method") : "raytrace";
  if (method != "raytrace" && method != "raytrace_plain" && method != "triangulation")
    return Error(400, "method: expected raytrace, raytrace_plain or triangulation (the engines that cast rays), got \"" + method + "\"");
  std::optional<int64_t> session;
  if (query.count("session")) {
    session = ParseId(query.at("session"));
    if (!session) return Error(400, "session: expected a positive integer, got \"" + query.at("session") + "\"");
    // As /sources: a session that is not the site's is not found (not an empty list).
    std::lock_guard<std::mutex> lock(mutex_);
    auto record = storage::Repository(*db_).GetSession(*session);
    if (!record.ok()) return StorageError("session " + std::to_string(*session), record.status());
    if (!*record || (*record)->site != found.site->name)
      return Error(404, "session: no session " + std::to_string(*session) + " on site \"" + found.site->name + "\"");
  }
  if (!maps_.query) return Error(404, "this server keeps no maps");
  struct Holder {
    std::mutex mutex;
    std::vector<mapping::MapRay> rays;
    bool engine_found = false;
  };
  auto holder = std::make_shared<Holder>();
  const bool answered = maps_.query(found.site->id, method, [holder, session](const mapping::MappingEngine* e) {
    std::lock_guard<std::mutex> lock(holder->mutex);
    holder->engine_found = e != nullptr;
    if (e) holder->rays = e->Rays(session);
  });
  std::lock_guard<std::mutex> lock(holder->mutex);
  if (!answered) return Error(503, "the maps are busy (a rebuild is running); try again shortly");
  if (!holder->engine_found) return Error(404, "site \"" + found.site->name + "\" has no " + method + " map");
  json::array rays;
  json::object counts;
  rays.reserve(holder->rays.size());
  for (const auto& r : holder->rays) {
    rays.push_back(json::object{{"session", r.session_id},
                                {"seq", r.seq},
                                {"x", mapping::JsonMetres(r.x)},
                                {"y", mapping::JsonMetres(r.y)},
                                {"azimuth_deg", mapping::JsonDegrees(r.azimuth)},
                                {"strength_db", mapping::JsonDecibels(r.strength_db)},
                                {"hit_range_m", r.hit_range_m ? json::value(mapping::JsonMetres(*r.hit_range_m)) : json::value(nullptr)},
                                {"rejection", r.rejection},
                                {"layer", r.layer}});
    counts[r.rejection] = (counts.contains(r.rejection) ? counts[r.rejection].as_int64() : 0) + 1;
  }
  return Json(200, json::object{{"site", found.site->name},
                                {"method", method},
                                {"session", session ? json::value(*session) : json::value(nullptr)},
                                {"counts", std::move(counts)},
                                {"rays", std::move(rays)}});
}

}  // namespace sonomap::api
