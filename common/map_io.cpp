#include "common/map_io.h"

#include <algorithm>

#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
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

// BGR of a colour map value in [0, 1] (OpenCV's inferno: dark is quiet).
cv::Vec3b Inferno(double t) {
  static const cv::Mat lut = [] {
    cv::Mat ramp(1, 256, CV_8UC1);
    for (int i = 0; i < 256; ++i) ramp.at<uint8_t>(0, i) = static_cast<uint8_t>(i);
    cv::Mat colours;
    cv::applyColorMap(ramp, colours, cv::COLORMAP_INFERNO);
    return colours;
  }();
  return lut.at<cv::Vec3b>(0, std::clamp(static_cast<int>(std::lround(t * 255)), 0, 255));
}

}  // namespace

Result<std::string> RenderMapPng(const OccupancyGrid& grid, const std::string& title, const MapLayer* layer,
                                 const std::vector<Eigen::Vector2d>& trajectory, const std::vector<MapMarker>& sources,
                                 const std::vector<MapSegment>& segments,
                                 const std::vector<std::pair<std::string, std::array<uint8_t, 3>>>& legend) {
  if (grid.width() <= 0 || grid.height() <= 0) return Status::Error("the map is empty");
  if (layer && layer->values.size() != static_cast<size_t>(grid.width()) * static_cast<size_t>(grid.height()))
    return Status::Error("the layer does not match the map's cells");
  const int scale = std::clamp(800 / std::max(grid.width(), grid.height()), 1, 16);
  constexpr int kMargin = 40, kBar = 90;
  const int w = grid.width() * scale, h = grid.height() * scale;
  cv::Mat image(h + 2 * kMargin, w + 2 * kMargin + (layer ? kBar : 0), CV_8UC3, cv::Scalar(255, 255, 255));
  const double span = layer ? std::max(layer->high - layer->low, 1e-9) : 1.0;
  for (int y = 0; y < grid.height(); ++y)
    for (int x = 0; x < grid.width(); ++x) {
      const Cell c = grid.at({x, y});
      cv::Scalar colour = c == Cell::kOccupied ? cv::Scalar(0, 0, 0)
                          : c == Cell::kFree   ? cv::Scalar(255, 255, 255)
                                               : cv::Scalar(190, 190, 190);
      if (layer) {
        const float v = layer->values[static_cast<size_t>(y) * static_cast<size_t>(grid.width()) + static_cast<size_t>(x)];
        if (std::isfinite(v)) {
          const cv::Vec3b b = Inferno((v - layer->low) / span);
          colour = cv::Scalar(b[0], b[1], b[2]);
        } else if (c == Cell::kOccupied) {
          colour = cv::Scalar(90, 90, 90);  // walls under a layer: grey, so black reads as quiet
        }
      }
      cv::rectangle(image, cv::Rect(kMargin + x * scale, kMargin + (grid.height() - 1 - y) * scale, scale, scale),
                    colour, cv::FILLED);
    }
  const auto pixel = [&](const Eigen::Vector2d& p) {
    const Eigen::Vector2d u = (p - grid.origin()) / grid.resolution() * scale;
    return cv::Point(kMargin + static_cast<int>(std::lround(u.x())), kMargin + h - static_cast<int>(std::lround(u.y())));
  };
  cv::rectangle(image, cv::Rect(kMargin - 1, kMargin - 1, w + 2, h + 2), cv::Scalar(0, 0, 0));
  const auto label = [&](const std::string& text, cv::Point at, const cv::Scalar& colour, double size = 0.45) {
    cv::putText(image, text, at, cv::FONT_HERSHEY_SIMPLEX, size, cv::Scalar(255, 255, 255), 3, cv::LINE_AA);  // a halo
    cv::putText(image, text, at, cv::FONT_HERSHEY_SIMPLEX, size, colour, 1, cv::LINE_AA);
  };
  for (const MapSegment& seg : segments)
    cv::line(image, pixel(seg.from), pixel(seg.to), cv::Scalar(seg.rgb[2], seg.rgb[1], seg.rgb[0]), 1, cv::LINE_AA);
  for (size_t i = 0; i < legend.size(); ++i) {
    const cv::Point at(kMargin + w + 12, kMargin + h - 14 * static_cast<int>(legend.size() - 1 - i));
    const auto& c = legend[i].second;
    cv::line(image, at + cv::Point(0, -4), at + cv::Point(14, -4), cv::Scalar(c[2], c[1], c[0]), 2, cv::LINE_AA);
    cv::putText(image, legend[i].first, at + cv::Point(18, 0), cv::FONT_HERSHEY_SIMPLEX, 0.35, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  for (size_t i = 1; i < trajectory.size(); ++i)
    cv::line(image, pixel(trajectory[i - 1]), pixel(trajectory[i]), cv::Scalar(200, 90, 20), 2, cv::LINE_AA);
  if (!trajectory.empty()) cv::circle(image, pixel(trajectory.front()), 4, cv::Scalar(200, 90, 20), cv::FILLED);
  const cv::Scalar marker_colour = layer ? cv::Scalar(200, 120, 0) : cv::Scalar(30, 30, 220);
  for (const MapMarker& s : sources) {
    const cv::Point p = pixel(s.position);
    // The rose: image y points down, so world angles are negated.
    constexpr double kRosePx = 22;
    const double rose_span = std::max(s.rose_top_db - s.rose_floor_db, 1e-9);
    for (const auto& petal : s.rose) {
      const double from_deg = -RadToDeg(petal.to), to_deg = -RadToDeg(petal.from);
      if (!petal.level_db) {
        cv::ellipse(image, p, {static_cast<int>(kRosePx * 0.35), static_cast<int>(kRosePx * 0.35)}, 0, from_deg, to_deg,
                    cv::Scalar(160, 160, 160), 1, cv::LINE_AA);
        continue;
      }
      const double t = std::clamp((*petal.level_db - s.rose_floor_db) / rose_span, 0.08, 1.0);
      const int r = static_cast<int>(std::lround(kRosePx * t));
      // Half-transparent, so that the layer shows through.
      cv::Mat petal_layer = image.clone();
      cv::ellipse(petal_layer, p, {r, r}, 0, from_deg, to_deg, cv::Scalar(80, 200, 80), cv::FILLED, cv::LINE_AA);
      cv::addWeighted(petal_layer, 0.55, image, 0.45, 0, image);
      cv::ellipse(image, p, {r, r}, 0, from_deg, to_deg, cv::Scalar(20, 90, 20), 1, cv::LINE_AA);
    }
    if (s.direction) {
      const cv::Point tip(p.x + static_cast<int>(std::lround(34 * std::cos(*s.direction))),
                          p.y - static_cast<int>(std::lround(34 * std::sin(*s.direction))));
      cv::arrowedLine(image, p, tip, marker_colour, 2, cv::LINE_AA, 0, 0.25);
    }
    cv::circle(image, p, 5, marker_colour, cv::FILLED);
    cv::circle(image, p, 5, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    label(s.label, {p.x + 7, p.y - 7}, marker_colour);
  }
  // The world origin, when it is on the map.
  const cv::Point o = pixel(Eigen::Vector2d::Zero());
  if (o.x >= kMargin && o.x <= kMargin + w && o.y >= kMargin && o.y <= kMargin + h) {
    cv::arrowedLine(image, o, {o.x + 25, o.y}, cv::Scalar(0, 0, 200), 1, cv::LINE_AA, 0, 0.3);
    cv::arrowedLine(image, o, {o.x, o.y - 25}, cv::Scalar(0, 150, 0), 1, cv::LINE_AA, 0, 0.3);
    label("origin", {o.x + 4, o.y + 14}, cv::Scalar(0, 0, 0));
  }
  // A scale bar of a round length about a fifth of the width.
  const double width_m = grid.width() * grid.resolution();
  double bar_m = std::pow(10.0, std::floor(std::log10(width_m / 5)));
  for (double m : {5.0, 2.0})
    if (bar_m * m <= width_m / 5) { bar_m *= m; break; }
  const int bar_px = static_cast<int>(std::lround(bar_m / grid.resolution() * scale));
  const int y = kMargin + h + 22;
  cv::line(image, {kMargin, y}, {kMargin + bar_px, y}, cv::Scalar(0, 0, 0), 2);
  char text[96];
  std::snprintf(text, sizeof text, "%g m", bar_m);
  label(text, {kMargin + bar_px + 8, y + 5}, cv::Scalar(0, 0, 0));
  std::snprintf(text, sizeof text, "%d x %d cells at %g m", grid.width(), grid.height(), grid.resolution());
  label(title.empty() ? std::string(text) : title, {kMargin, kMargin - 14}, cv::Scalar(0, 0, 0), title.empty() ? 0.45 : 0.5);
  if (layer) {
    // The colour bar, high at the top.
    const int x0 = kMargin + w + 25, bar_h = std::min(h, 300);
    for (int i = 0; i < bar_h; ++i) {
      const cv::Vec3b b = Inferno(1.0 - static_cast<double>(i) / std::max(bar_h - 1, 1));
      cv::line(image, {x0, kMargin + i}, {x0 + 16, kMargin + i}, cv::Scalar(b[0], b[1], b[2]));
    }
    cv::rectangle(image, cv::Rect(x0 - 1, kMargin - 1, 18, bar_h + 2), cv::Scalar(0, 0, 0));
    for (int k = 0; k <= 4; ++k) {
      const double v = layer->high - (layer->high - layer->low) * k / 4.0;
      // Whole numbers for dB over tens; a probability needs its decimals.
      const double span = layer->high - layer->low;
      std::snprintf(text, sizeof text, span >= 8 ? "%.0f" : span >= 0.8 ? "%.2f" : "%.3f", v);
      label(text, {x0 + 20, kMargin + (bar_h - 1) * k / 4 + 4}, cv::Scalar(0, 0, 0), 0.4);
    }
    label(layer->unit, {x0 - 4, kMargin + bar_h + 18}, cv::Scalar(0, 0, 0), 0.4);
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
