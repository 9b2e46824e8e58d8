#include "common/map_io.h"

#include <algorithm>

#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <opencv2/core/utils/logger.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <tuple>

#include "common/pose2.h"

#include "common/output_file.h"

namespace sonomap {
namespace {

namespace fs = std::filesystem;

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

std::string Unquote(const std::string& s) {
  if (s.size() >= 2 && (s.front() == '"' || s.front() == '\'') && s.back() == s.front())
    return s.substr(1, s.size() - 2);
  return s;
}

// The map YAML is a flat mapping of scalars and one flow list (origin);
// this reads exactly that subset and says so when it meets anything else.
Result<std::map<std::string, std::string>> ParseFlatYaml(const std::string& text) {
  std::map<std::string, std::string> out;
  std::istringstream in(text);
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    std::string content = line;
    bool quoted = false;
    for (size_t i = 0; i < content.size(); ++i) {
      if (content[i] == '"' || content[i] == '\'') quoted = !quoted;
      if (content[i] == '#' && !quoted) {
        content.resize(i);
        break;
      }
    }
    content = Trim(content);
    if (content.empty() || content == "---") continue;
    const auto colon = content.find(':');
    if (colon == std::string::npos || line[0] == ' ' || line[0] == '\t')
      return Status::Error("line " + std::to_string(line_no) + ": expected 'key: value', got \"" +
                           content + "\"");
    out[Trim(content.substr(0, colon))] = Unquote(Trim(content.substr(colon + 1)));
  }
  return out;
}

Result<double> ParseNumber(const std::string& key, const std::string& value) {
  double v = 0;
  const char* end = value.data() + value.size();
  auto [ptr, ec] = std::from_chars(value.data(), end, v);
  if (ec != std::errc() || ptr != end || !std::isfinite(v))
    return Status::Error(key + ": expected a number, got \"" + value + "\"");
  return v;
}

Result<std::vector<double>> ParseNumberList(const std::string& key, const std::string& value) {
  if (value.size() < 2 || value.front() != '[' || value.back() != ']')
    return Status::Error(key + ": expected a list [x, y, yaw], got \"" + value + "\"");
  std::vector<double> out;
  std::stringstream items(value.substr(1, value.size() - 2));
  std::string item;
  while (std::getline(items, item, ',')) {
    auto v = ParseNumber(key, Trim(item));
    if (!v.ok()) return v.status();
    out.push_back(*v);
  }
  return out;
}

}  // namespace

void SilenceOpenCvLogging() { cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT); }

Result<OccupancyGrid> LoadMap(const std::string& yaml_path) {
  std::ifstream file(yaml_path);
  if (!file) return Status::Error(yaml_path + ": cannot open");
  std::stringstream text;
  text << file.rdbuf();
  auto parsed = ParseFlatYaml(text.str());
  if (!parsed.ok()) return parsed.status().WithContext(yaml_path);
  auto& kv = *parsed;
  const auto fail = [&](const std::string& message) {
    return Status::Error(yaml_path + ": " + message);
  };
  for (const char* key : {"image", "resolution", "origin"})
    if (!kv.count(key)) return fail(std::string("missing key '") + key + "'");

  auto resolution = ParseNumber("resolution", kv["resolution"]);
  if (!resolution.ok()) return fail(resolution.message());
  if (*resolution <= 0) return fail("resolution: expected a positive number, got " + kv["resolution"]);
  auto origin = ParseNumberList("origin", kv["origin"]);
  if (!origin.ok()) return fail(origin.message());
  if (origin->size() != 3) return fail("origin: expected 3 numbers [x, y, yaw], got " + kv["origin"]);
  if ((*origin)[2] != 0.0) return fail("origin: a non-zero yaw is not supported, got " + kv["origin"]);

  const auto number_or = [&](const char* key, double fallback) -> Result<double> {
    return kv.count(key) ? ParseNumber(key, kv[key]) : Result<double>(fallback);
  };
  auto negate = number_or("negate", 0);
  auto occupied_thresh = number_or("occupied_thresh", 0.65);
  auto free_thresh = number_or("free_thresh", 0.196);
  for (const auto* r : {&negate, &occupied_thresh, &free_thresh})
    if (!r->ok()) return fail(r->message());
  if (*negate != 0 && *negate != 1) return fail("negate: expected 0 or 1, got " + kv["negate"]);
  if (!(*free_thresh >= 0 && *free_thresh < *occupied_thresh && *occupied_thresh <= 1))
    return fail("free_thresh/occupied_thresh: expected 0 <= free_thresh < occupied_thresh <= 1, got " +
                kv["free_thresh"] + "/" + kv["occupied_thresh"]);
  const std::string mode = kv.count("mode") ? kv["mode"] : "trinary";
  if (mode != "trinary" && mode != "scale" && mode != "raw")
    return fail("mode: expected trinary, scale or raw, got \"" + mode + "\"");

  fs::path image_path = kv["image"];
  if (image_path.is_relative()) image_path = fs::path(yaml_path).parent_path() / image_path;
  std::error_code ec;  // a name too long for the file system is bad input too, not an exception
  if (!fs::exists(image_path, ec))
    return fail("image: " + (ec ? "cannot open " + image_path.string() + ": " + ec.message() : "file not found: " + image_path.string()));
  const cv::Mat image = cv::imread(image_path.string(), cv::IMREAD_GRAYSCALE);
  if (image.empty()) return fail("image: cannot read " + image_path.string());

  OccupancyGrid grid(image.cols, image.rows, *resolution, {(*origin)[0], (*origin)[1]});
  for (int row = 0; row < image.rows; ++row) {
    const uint8_t* pixels = image.ptr<uint8_t>(row);
    const int y = image.rows - 1 - row;  // image top row = maximum y
    for (int x = 0; x < image.cols; ++x) {
      const int v = pixels[x];
      Cell cell;
      if (mode == "raw") {
        cell = v == 255 ? Cell::kUnknown : (v >= 100 * *occupied_thresh ? Cell::kOccupied : Cell::kFree);
      } else {
        const double p = *negate ? v / 255.0 : (255 - v) / 255.0;
        cell = p > *occupied_thresh ? Cell::kOccupied : (p < *free_thresh ? Cell::kFree : Cell::kUnknown);
      }
      grid.set({x, y}, cell);
    }
  }
  return grid;
}

std::string EncodeMapPgm(const OccupancyGrid& grid) {
  std::string out = "P5\n" + std::to_string(grid.width()) + " " + std::to_string(grid.height()) + "\n255\n";
  const size_t header = out.size();
  out.resize(header + static_cast<size_t>(grid.width()) * static_cast<size_t>(grid.height()));
  for (int y = 0; y < grid.height(); ++y) {
    char* row = out.data() + header + static_cast<size_t>(grid.height() - 1 - y) * static_cast<size_t>(grid.width());
    for (int x = 0; x < grid.width(); ++x) {
      const Cell c = grid.at({x, y});
      row[x] = static_cast<char>(c == Cell::kOccupied ? 0 : (c == Cell::kFree ? 254 : 205));
    }
  }
  return out;
}

std::string MapYaml(const OccupancyGrid& grid, const std::string& image_name) {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "image: %s\nmode: trinary\nresolution: %.17g\norigin: [%.17g, %.17g, 0]\n"
                "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
                image_name.c_str(), grid.resolution(), grid.origin().x(), grid.origin().y());
  return buf;
}

Status SaveMap(const OccupancyGrid& grid, const std::string& yaml_path) {
  const fs::path yaml(yaml_path);
  const fs::path image_name = yaml.stem().string() + ".pgm";
  const fs::path image_path = yaml.parent_path() / image_name;
  PendingOutput pending_image(image_path.string()), pending_yaml(yaml_path);
  for (const auto& [path, bytes, name] : {std::tuple{pending_image.path(), EncodeMapPgm(grid), image_path.string()},
                                          std::tuple{pending_yaml.path(), MapYaml(grid, image_name.string()), yaml_path}}) {
    std::ofstream out(path, std::ios::binary);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.close();
    if (!out) return Status::Error(name + ": cannot write");
  }
  SONOMAP_RETURN_IF_ERROR(pending_image.Commit());
  return pending_yaml.Commit();
}

namespace {

// BGR of the layers' colour map at t in [0, 1]: viridis (colour_policy.h in
// mapping/, the viewer's too), whose foot is dark violet, not the black of
// walls, and which reads in grey and to colour-blind eyes.
cv::Vec3b Viridis(double t) {
  static const cv::Mat lut = [] {
    cv::Mat ramp(1, 256, CV_8UC1);
    for (int i = 0; i < 256; ++i) ramp.at<uint8_t>(0, i) = static_cast<uint8_t>(i);
    cv::Mat colours;
    cv::applyColorMap(ramp, colours, cv::COLORMAP_VIRIDIS);
    return colours;
  }();
  return lut.at<cv::Vec3b>(0, std::clamp(static_cast<int>(std::lround(t * 255)), 0, 255));
}

// Where labels may go: rectangles already drawn on (markers, labels, the
// colour bar), so that no label covers another or a marker.
class LabelPlacer {
 public:
  explicit LabelPlacer(cv::Rect area) : area_(area) {}
  void Take(const cv::Rect& r) { taken_.push_back(r); }
  // The first of eight places around `at` (right first) where `size` fits
  // inside the area and on nothing taken; none when every place is taken.
  std::optional<cv::Point> Place(cv::Point at, cv::Size size, int gap) {
    const cv::Point offsets[] = {{gap, -gap},  {gap, size.height + gap},   {-gap - size.width, -gap},
                                 {-gap - size.width, size.height + gap}, {-size.width / 2, -gap - 4},
                                 {-size.width / 2, size.height + gap + 4}, {gap + 4, size.height / 2},
                                 {-gap - 4 - size.width, size.height / 2}};
    for (const cv::Point& o : offsets) {
      const cv::Point baseline = at + o;
      const cv::Rect box(baseline.x - 2, baseline.y - size.height - 2, size.width + 4, size.height + 5);
      if ((box & area_) != box) continue;
      if (std::any_of(taken_.begin(), taken_.end(), [&](const cv::Rect& t) { return (t & box).area() > 0; })) continue;
      taken_.push_back(box);
      return baseline;
    }
    return std::nullopt;
  }

 private:
  cv::Rect area_;
  std::vector<cv::Rect> taken_;
};

}  // namespace

Result<std::string> RenderMapPng(const OccupancyGrid& grid, const std::string& title, const MapLayer* layer,
                                 const std::vector<Eigen::Vector2d>& trajectory, const std::vector<MapMarker>& sources,
                                 const std::vector<MapSegment>& segments,
                                 const std::vector<std::pair<std::string, std::array<uint8_t, 3>>>& legend) {
  if (grid.width() <= 0 || grid.height() <= 0) return Status::Error("the map is empty");
  if (layer && layer->values.size() != static_cast<size_t>(grid.width()) * static_cast<size_t>(grid.height()))
    return Status::Error("the layer does not match the map's cells");
  const int scale = std::clamp(800 / std::max(grid.width(), grid.height()), 1, 16);
  constexpr int kMargin = 40, kPanel = 230;  // the panel: the colour bar and the key
  const int w = grid.width() * scale, h = grid.height() * scale;
  const bool has_notes = layer && !layer->note.empty();
  const int top = kMargin + (has_notes ? 18 : 0);
  cv::Mat image(h + top + kMargin, w + 2 * kMargin + kPanel, CV_8UC3, cv::Scalar(255, 255, 255));
  const double span = layer ? std::max(layer->high - layer->low, 1e-9) : 1.0;
  const auto cell_rect = [&](int x, int y) { return cv::Rect(kMargin + x * scale, top + (grid.height() - 1 - y) * scale, scale, scale); };
  // Under a layer, walls are mid grey and unknown light grey, so that the
  // colour map's dark foot reads as quiet, not as a wall.
  const cv::Scalar wall = layer ? cv::Scalar(110, 110, 110) : cv::Scalar(0, 0, 0);
  for (int y = 0; y < grid.height(); ++y)
    for (int x = 0; x < grid.width(); ++x) {
      const Cell c = grid.at({x, y});
      const cv::Scalar colour = c == Cell::kOccupied ? wall : c == Cell::kFree ? cv::Scalar(255, 255, 255) : cv::Scalar(200, 200, 200);
      cv::rectangle(image, cell_rect(x, y), colour, cv::FILLED);
    }
  if (layer) {
    // The layer's cells. A layer that holds few cells (the intensity map
    // keeps only the cells its lasers saw: a line along the walls) is drawn
    // as a disc of at least kStampPx around each cell, quietest first, so
    // that what was observed can be seen at any scale; a dense layer (a
    // probability field) cell by cell.
    std::vector<std::pair<float, int>> cells;
    for (size_t i = 0; i < layer->values.size(); ++i)
      if (std::isfinite(layer->values[i])) cells.push_back({layer->values[i], static_cast<int>(i)});
    constexpr int kStampPx = 4;
    const bool sparse = cells.size() * 20 < layer->values.size() && scale < 2 * kStampPx + 1;
    std::sort(cells.begin(), cells.end());
    for (const auto& [v, i] : cells) {
      const cv::Vec3b b = Viridis((v - layer->low) / span);
      const cv::Rect r = cell_rect(i % grid.width(), i / grid.width());
      if (sparse) cv::circle(image, (r.tl() + r.br()) / 2, std::max(kStampPx, scale / 2), cv::Scalar(b[0], b[1], b[2]), cv::FILLED, cv::LINE_AA);
      else cv::rectangle(image, r, cv::Scalar(b[0], b[1], b[2]), cv::FILLED);
    }
  }
  const auto pixel = [&](const Eigen::Vector2d& p) {
    const Eigen::Vector2d u = (p - grid.origin()) / grid.resolution() * scale;
    return cv::Point(kMargin + static_cast<int>(std::lround(u.x())), top + h - static_cast<int>(std::lround(u.y())));
  };
  cv::rectangle(image, cv::Rect(kMargin - 1, top - 1, w + 2, h + 2), cv::Scalar(0, 0, 0));
  const auto label = [&](const std::string& text, cv::Point at, const cv::Scalar& colour, double size = 0.45) {
    cv::putText(image, text, at, cv::FONT_HERSHEY_SIMPLEX, size, cv::Scalar(255, 255, 255), 3, cv::LINE_AA);  // a halo
    cv::putText(image, text, at, cv::FONT_HERSHEY_SIMPLEX, size, colour, 1, cv::LINE_AA);
  };
  const auto text_size = [](const std::string& text, double size) {
    int baseline = 0;
    return cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, size, 1, &baseline);
  };
  for (const MapSegment& seg : segments)
    cv::line(image, pixel(seg.from), pixel(seg.to), cv::Scalar(seg.rgb[2], seg.rgb[1], seg.rgb[0]), 1, cv::LINE_AA);
  for (size_t i = 1; i < trajectory.size(); ++i)
    cv::line(image, pixel(trajectory[i - 1]), pixel(trajectory[i]), cv::Scalar(200, 90, 20), 2, cv::LINE_AA);
  if (!trajectory.empty()) cv::circle(image, pixel(trajectory.front()), 4, cv::Scalar(200, 90, 20), cv::FILLED);
  const cv::Scalar marker_colour = layer ? cv::Scalar(40, 40, 230) : cv::Scalar(30, 30, 220);
  constexpr double kRosePx = 22;
  bool any_rose = false, any_unobserved = false, any_arrow = false;
  for (const MapMarker& s : sources) {
    const cv::Point p = pixel(s.position);
    // The rose: image y points down, so world angles are negated.
    const double rose_span = std::max(s.rose_top_db - s.rose_floor_db, 1e-9);
    for (const auto& petal : s.rose) {
      any_rose = true;
      const double from_deg = -RadToDeg(petal.to), to_deg = -RadToDeg(petal.from);
      if (!petal.level_db) {
        any_unobserved = true;
        cv::ellipse(image, p, {static_cast<int>(kRosePx * 0.35), static_cast<int>(kRosePx * 0.35)}, 0, from_deg, to_deg,
                    cv::Scalar(160, 160, 160), 1, cv::LINE_AA);
        continue;
      }
      const double t = std::clamp((*petal.level_db - s.rose_floor_db) / rose_span, 0.08, 1.0);
      const int r = static_cast<int>(std::lround(kRosePx * t));
      // Half-transparent, so that the layer shows through.
      cv::Mat petal_layer = image.clone();
      // On a dB layer a petal takes the layer's colour for its level, as
      // the viewer's roses do; else green.
      cv::Scalar fill(80, 200, 80);
      if (layer && layer->unit.rfind("dB", 0) == 0) {
        const cv::Vec3b b = Viridis((*petal.level_db - layer->low) / span);
        fill = cv::Scalar(b[0], b[1], b[2]);
      }
      cv::ellipse(petal_layer, p, {r, r}, 0, from_deg, to_deg, fill, cv::FILLED, cv::LINE_AA);
      cv::addWeighted(petal_layer, 0.55, image, 0.45, 0, image);
      cv::ellipse(image, p, {r, r}, 0, from_deg, to_deg, cv::Scalar(40, 40, 40), 1, cv::LINE_AA);
    }
    if (s.direction) {
      any_arrow = true;
      const cv::Point tip(p.x + static_cast<int>(std::lround(34 * std::cos(*s.direction))),
                          p.y - static_cast<int>(std::lround(34 * std::sin(*s.direction))));
      cv::arrowedLine(image, p, tip, marker_colour, 2, cv::LINE_AA, 0, 0.25);
    }
    cv::circle(image, p, 5, marker_colour, cv::FILLED);
    cv::circle(image, p, 5, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  // Labels where they cover no marker and no other label, inside the map:
  // the full label, else its number alone; the strongest sources first.
  // A label starts outside its marker's rose, and no label crosses an arrow.
  LabelPlacer placer(cv::Rect(kMargin, top, w, h));
  for (const MapMarker& s : sources) {
    const cv::Point p = pixel(s.position);
    placer.Take(cv::Rect(p.x - 6, p.y - 6, 13, 13));
    if (s.direction)
      for (int d = 6; d <= 34; d += 6)
        placer.Take(cv::Rect(p.x + static_cast<int>(std::lround(d * std::cos(*s.direction))) - 4,
                             p.y - static_cast<int>(std::lround(d * std::sin(*s.direction))) - 4, 9, 9));
  }
  for (const MapMarker& s : sources) {
    const cv::Point p = pixel(s.position);
    const std::string number = s.label.substr(0, s.label.find(':'));
    const int gap = s.rose.empty() ? 7 : static_cast<int>(kRosePx * 0.75);
    for (const std::string& text : {s.label, number}) {
      if (auto at = placer.Place(p, text_size(text, 0.45), gap)) {
        label(text, *at, marker_colour);
        break;
      }
    }
  }
  // The world origin, when it is on the map.
  const cv::Point o = pixel(Eigen::Vector2d::Zero());
  if (o.x >= kMargin && o.x <= kMargin + w && o.y >= top && o.y <= top + h) {
    cv::arrowedLine(image, o, {o.x + 25, o.y}, cv::Scalar(0, 0, 200), 1, cv::LINE_AA, 0, 0.3);
    cv::arrowedLine(image, o, {o.x, o.y - 25}, cv::Scalar(0, 150, 0), 1, cv::LINE_AA, 0, 0.3);
    placer.Take(cv::Rect(o.x, o.y - 4, 26, 9));
    placer.Take(cv::Rect(o.x - 4, o.y - 26, 9, 27));
    if (auto at = placer.Place(o, text_size("origin", 0.45), 4)) label("origin", *at, cv::Scalar(0, 0, 0));
  }
  // A scale bar of a round length about a fifth of the width.
  const double width_m = grid.width() * grid.resolution();
  double bar_m = std::pow(10.0, std::floor(std::log10(width_m / 5)));
  for (double m : {5.0, 2.0})
    if (bar_m * m <= width_m / 5) { bar_m *= m; break; }
  const int bar_px = static_cast<int>(std::lround(bar_m / grid.resolution() * scale));
  const int y = top + h + 22;
  cv::line(image, {kMargin, y}, {kMargin + bar_px, y}, cv::Scalar(0, 0, 0), 2);
  char text[160];
  std::snprintf(text, sizeof text, "%g m", bar_m);
  label(text, {kMargin + bar_px + 8, y + 5}, cv::Scalar(0, 0, 0));
  std::snprintf(text, sizeof text, "%d x %d cells at %g m", grid.width(), grid.height(), grid.resolution());
  label(title.empty() ? std::string(text) : title, {kMargin, kMargin - 14}, cv::Scalar(0, 0, 0), title.empty() ? 0.45 : 0.5);
  if (has_notes) label(layer->note, {kMargin, kMargin + 4}, cv::Scalar(0, 0, 160), 0.42);
  // The panel: the colour bar, then the key, top to bottom.
  const int x0 = kMargin + w + 20;
  int key_y = top;
  if (layer) {
    const int bar_h = std::clamp(h / 2, 120, 300);
    for (int i = 0; i < bar_h; ++i) {
      const cv::Vec3b b = Viridis(1.0 - static_cast<double>(i) / std::max(bar_h - 1, 1));
      cv::line(image, {x0, top + i}, {x0 + 16, top + i}, cv::Scalar(b[0], b[1], b[2]));
    }
    cv::rectangle(image, cv::Rect(x0 - 1, top - 1, 18, bar_h + 2), cv::Scalar(0, 0, 0));
    for (int k = 0; k <= 4; ++k) {
      const double v = layer->high - (layer->high - layer->low) * k / 4.0;
      // Whole numbers for dB over tens; a probability needs its decimals.
      const double range = layer->high - layer->low;
      std::snprintf(text, sizeof text, range >= 8 ? "%.0f" : range >= 0.8 ? "%.2f" : "%.3f", v);
      label(text, {x0 + 20, top + (bar_h - 1) * k / 4 + 4}, cv::Scalar(0, 0, 0), 0.4);
    }
    // The unit may be long ("dB SPL re 1 m, 1-5 kHz"): a line per comma.
    key_y = top + bar_h + 18;
    size_t from = 0;
    while (from < layer->unit.size()) {
      const size_t comma = layer->unit.find(", ", from);
      label(layer->unit.substr(from, comma == std::string::npos ? std::string::npos : comma - from), {x0 - 4, key_y}, cv::Scalar(0, 0, 0), 0.4);
      key_y += 15;
      from = comma == std::string::npos ? layer->unit.size() : comma + 2;
    }
    key_y += 8;
  }
  // The key of what is drawn: the caller's lines (rays by kind), then the
  // marks this picture uses.
  std::vector<std::pair<std::string, cv::Scalar>> key;
  for (const auto& [name, c] : legend) key.push_back({name, cv::Scalar(c[2], c[1], c[0])});
  if (layer) key.push_back({"wall: grey (no value)", cv::Scalar(110, 110, 110)});
  if (!sources.empty()) key.push_back({layer ? "source: rank, level" : "source", marker_colour});
  if (any_rose) key.push_back({"rose: level per sector,", cv::Scalar(40, 40, 40)}), key.push_back({"  its top 15 dB", cv::Scalar()});
  if (any_unobserved) key.push_back({"grey arc: sector not heard", cv::Scalar(160, 160, 160)});
  if (any_arrow) key.push_back({"arrow: the way it faces", marker_colour});
  if (!trajectory.empty()) key.push_back({"robot's path", cv::Scalar(200, 90, 20)});
  for (const auto& [name, c] : key) {
    if (key_y > image.rows - 8) break;
    const bool continuation = name.rfind("  ", 0) == 0;
    if (!continuation) cv::line(image, {x0 - 4, key_y - 4}, {x0 + 10, key_y - 4}, c, 2, cv::LINE_AA);
    cv::putText(image, name, {x0 + 14, key_y}, cv::FONT_HERSHEY_SIMPLEX, 0.38, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    key_y += 15;
  }
  std::vector<uchar> png;
  try {
    if (!cv::imencode(".png", image, png)) return Status::Error("cannot encode the PNG");
  } catch (const cv::Exception& e) {
    return Status::Error(std::string("cannot encode the PNG: ") + e.what());
  }
  return std::string(png.begin(), png.end());
}

Status SaveMapPng(const OccupancyGrid& grid, const std::string& png_path, const std::vector<Eigen::Vector2d>& trajectory,
                  const std::vector<MapMarker>& sources) {
  if (grid.width() <= 0 || grid.height() <= 0) return Status::Error(png_path + ": the map is empty");
  auto png = RenderMapPng(grid, "", nullptr, trajectory, sources);
  if (!png.ok()) return png.status().WithContext(png_path);
  PendingOutput pending(png_path);
  std::ofstream out(pending.path(), std::ios::binary);
  out.write(png->data(), static_cast<std::streamsize>(png->size()));
  out.close();
  if (!out) return Status::Error(png_path + ": cannot write");
  return pending.Commit();
}

}  // namespace sonomap
