#include "robot_agent/sim/world_generator.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <boost/json.hpp>

#include "common/json_text.h"
#include "robot_agent/sim/motion.h"
#include "robot_agent/sim/scenario.h"

namespace sonomap::sim {
namespace {

namespace json = boost::json;
using Point = std::array<double, 2>;

constexpr double kPi = 3.14159265358979323846;
constexpr double kWallThickness = 0.1;
constexpr double kRobotRadius = 0.2;
constexpr double kSpeedOfSound = 343.0;

double Distance(Point a, Point b) { return std::hypot(a[0] - b[0], a[1] - b[1]); }

double SegmentDistance(Point p, Point a, Point b) {
  const double dx = b[0] - a[0], dy = b[1] - a[1];
  const double length2 = dx * dx + dy * dy;
  const double t = length2 > 0 ? std::clamp(((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / length2, 0.0, 1.0) : 0.0;
  return Distance(p, {a[0] + t * dx, a[1] + t * dy});
}

bool InsidePolygon(Point p, const std::vector<Point>& polygon) {
  bool inside = false;
  for (size_t i = 0, j = polygon.size() - 1; i < polygon.size(); j = i++) {
    const Point a = polygon[i], b = polygon[j];
    if ((a[1] > p[1]) != (b[1] > p[1]) && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0]) inside = !inside;
  }
  return inside;
}

// A floor plan: wall polylines, the region the robot and sources may use
// (inside `outer`, outside every `hole`), the boundary edges a source may
// stand against (each with its inward normal) and the path's waypoints.
struct Plan {
  struct Wall {
    std::vector<Point> points;
    bool closed = true;
  };
  std::vector<Wall> walls;
  std::vector<Point> outer;
  std::vector<std::vector<Point>> holes;
  struct Edge {
    Point a, b, inward;
  };
  std::vector<Edge> edges;
  std::vector<Point> corners;  // convex corners of the floor, with their inward bisector below
  std::vector<Point> corner_inward;
  std::vector<Point> loop;     // a closed loop of waypoints (the first is the start)
  double floor_area = 0, wall_length = 0;
};

// Edges of a counter-clockwise polygon with inward (left) normals, and its convex corners.
void AddBoundary(Plan& plan, const std::vector<Point>& polygon, bool counter_clockwise) {
  const size_t n = polygon.size();
  for (size_t i = 0; i < n; ++i) {
    const Point a = polygon[i], b = polygon[(i + 1) % n];
    const double length = Distance(a, b);
    const double sign = counter_clockwise ? 1.0 : -1.0;
    plan.edges.push_back({a, b, {-sign * (b[1] - a[1]) / length, sign * (b[0] - a[0]) / length}});
    plan.wall_length += length;
  }
  if (!counter_clockwise) return;
  for (size_t i = 0; i < n; ++i) {
    const Point prev = polygon[(i + n - 1) % n], at = polygon[i], next = polygon[(i + 1) % n];
    const double cross = (at[0] - prev[0]) * (next[1] - at[1]) - (at[1] - prev[1]) * (next[0] - at[0]);
    if (cross <= 0) continue;  // reflex
    const double ux = (prev[0] - at[0]) / Distance(prev, at) + (next[0] - at[0]) / Distance(next, at);
    const double uy = (prev[1] - at[1]) / Distance(prev, at) + (next[1] - at[1]) / Distance(next, at);
    const double u = std::hypot(ux, uy);
    plan.corners.push_back(at);
    plan.corner_inward.push_back({ux / u, uy / u});
  }
}

double Area(const std::vector<Point>& polygon) {
  double twice = 0;
  for (size_t i = 0, j = polygon.size() - 1; i < polygon.size(); j = i++)
    twice += polygon[j][0] * polygon[i][1] - polygon[i][0] * polygon[j][1];
  return std::abs(twice) / 2;
}

class Draw {
 public:
  explicit Draw(uint64_t seed) : rng_(seed) {}
  double Uniform(double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng_); }
  int Integer(int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(rng_); }
  bool Chance(double p) { return Uniform(0, 1) < p; }
  template <typename T>
  const T& Pick(const std::vector<T>& items) { return items[static_cast<size_t>(Integer(0, static_cast<int>(items.size()) - 1))]; }

 private:
  std::mt19937_64 rng_;
};

Plan MakePlan(const std::string& world_class, Draw& draw) {
  Plan plan;
  const double margin = draw.Uniform(0.9, 1.4);  // the loop's distance from the walls
  if (world_class == "room") {
    const double w = draw.Uniform(4, 14), h = draw.Uniform(4, 14);
    plan.outer = {{0, 0}, {w, 0}, {w, h}, {0, h}};
    plan.loop = {{margin, margin}, {w - margin, margin}, {w - margin, h - margin}, {margin, h - margin}};
  } else if (world_class == "l_shape") {
    const double w = draw.Uniform(6, 20), h = draw.Uniform(6, 20);
    const double cut_w = w * draw.Uniform(0.35, 0.6), cut_h = h * draw.Uniform(0.35, 0.6);  // the corner cut away
    const double x2 = w - cut_w, y2 = h - cut_h;
    plan.outer = {{0, 0}, {w, 0}, {w, y2}, {x2, y2}, {x2, h}, {0, h}};
    plan.loop = {{margin, margin},           {w - margin, margin}, {w - margin, y2 - margin},
                 {x2 - margin, y2 - margin}, {x2 - margin, h - margin}, {margin, h - margin}};
  } else if (world_class == "corridor") {
    const double w = draw.Uniform(8, 20), h = draw.Uniform(8, 20), c = draw.Uniform(1.6, 3.0);
    plan.outer = {{0, 0}, {w, 0}, {w, h}, {0, h}};
    plan.holes = {{{c, c}, {c, h - c}, {w - c, h - c}, {w - c, c}}};  // clockwise: its edges face the corridor
    const double m = c / 2;
    plan.loop = {{m, m}, {w - m, m}, {w - m, h - m}, {m, h - m}};
  } else {  // rooms: two rooms side by side, a door in the wall between
    const double wa = draw.Uniform(4, 10), wb = draw.Uniform(4, 10), h = draw.Uniform(4, 10);
    const double door = 1.2, door_y = draw.Uniform(1.0, h - 1.0 - door);
    plan.outer = {{0, 0}, {wa + wb, 0}, {wa + wb, h}, {0, h}};
    plan.walls.push_back({{{wa, 0}, {wa, door_y}}, false});
    plan.walls.push_back({{{wa, door_y + door}, {wa, h}}, false});
    plan.wall_length += h - door;
    const double y = door_y + door / 2;
    // Round room A, through the door, round room B, and back.
    plan.loop = {{margin, margin},          {wa - margin, margin},       {wa - margin, y},
                 {wa + margin, y},          {wa + margin, margin},       {wa + wb - margin, margin},
                 {wa + wb - margin, h - margin}, {wa + margin, h - margin}, {wa + margin, y},
                 {wa - margin, y},          {wa - margin, h - margin},   {margin, h - margin}};
  }
  plan.walls.push_back({plan.outer, true});
  AddBoundary(plan, plan.outer, true);
  plan.floor_area = Area(plan.outer);
  for (const auto& hole : plan.holes) {
    plan.walls.push_back({hole, true});
    AddBoundary(plan, hole, false);
    plan.floor_area -= Area(hole);
  }
  return plan;
}

// The free floor: inside the outer wall, outside the holes, `clearance` from every wall.
bool OnFloor(const Plan& plan, Point p, double clearance) {
  if (!InsidePolygon(p, plan.outer)) return false;
  for (const auto& hole : plan.holes)
    if (InsidePolygon(p, hole)) return false;
  for (const auto& wall : plan.walls) {
    const size_t n = wall.points.size();
    for (size_t i = 0; i + (wall.closed ? 0 : 1) < n; ++i)
      if (SegmentDistance(p, wall.points[i], wall.points[(i + 1) % n]) < clearance) return false;
  }
  return true;
}

double PathDistance(const std::vector<Point>& loop, Point p) {
  double best = 1e9;
  for (size_t i = 0; i < loop.size(); ++i) best = std::min(best, SegmentDistance(p, loop[i], loop[(i + 1) % loop.size()]));
  return best;
}

json::array P(Point p) { return json::array{p[0], p[1]}; }

json::object Array(Draw& draw, double& min_pitch) {
  const std::vector<std::string> kinds = {"circular", "grid", "linear"};
  const std::string kind = draw.Pick(kinds);
  const double height = draw.Uniform(0.4, 1.0);
  const double fs = draw.Pick(std::vector<double>{16000, 44100, 48000});
  if (kind == "circular") {
    const int mics = draw.Integer(4, 16);
    const double diameter = draw.Uniform(0.04, 0.3);
    min_pitch = diameter * std::sin(kPi / mics);  // the chord between neighbours
    return {{"type", "circular"}, {"mics", mics}, {"diameter", diameter}, {"height", height}, {"fs", fs}};
  }
  json::array positions;
  if (kind == "grid") {
    const double pitch = draw.Uniform(0.02, 0.06);
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) positions.push_back(json::array{(i - 1.5) * pitch, (j - 1.5) * pitch, height});
    min_pitch = pitch;
  } else {
    const int mics = draw.Integer(4, 8);
    const double pitch = draw.Uniform(0.03, 0.06);
    for (int i = 0; i < mics; ++i) positions.push_back(json::array{0.0, (i - (mics - 1) / 2.0) * pitch, height});
    min_pitch = pitch;
  }
  return {{"type", "positions"}, {"positions", positions}, {"height", height}, {"fs", fs}};
}

bool Crosses(Point a, Point b, Point c, Point d) {
  const auto side = [](Point p, Point q, Point r) { return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]); };
  const double d1 = side(c, d, a), d2 = side(c, d, b), d3 = side(a, b, c), d4 = side(a, b, d);
  return ((d1 > 0) != (d2 > 0)) && ((d3 > 0) != (d4 > 0));
}

// The pattern's gain in pressure, as the simulator's Directivity::Gain.
double PatternGain(const std::string& pattern, double angle) {
  const double c = std::cos(angle);
  if (pattern == "cardioid") return 0.5 * (1 + c);
  if (pattern == "supercardioid") return std::abs(0.366 + 0.634 * c);
  return 1.0;
}

}  // namespace

std::vector<TimedPoint> DrivenPath(const Robot& robot, double step_s) {
  PathFollower follower(robot);
  std::vector<TimedPoint> out{{{robot.start.x, robot.start.y}, 0.0}};
  // Bounded: ten times the follower's own conservative estimate.
  const double until_s = 10 * follower.EstimatedDuration() + 10;
  for (double t = step_s; !follower.finished() && t <= until_s; t += step_s) {
    follower.Step(step_s);
    out.push_back({{follower.pose().x, follower.pose().y}, t});
  }
  return out;
}

std::vector<bool> AudibleSources(const std::vector<HeardSource>& sources, const std::vector<std::array<Point, 2>>& walls,
                                 const std::vector<TimedPoint>& path, double array_height, size_t microphones,
                                 double absorption_area_m2, double background_db, double self_noise_db) {
  const auto sounds = [](const HeardSource& s, double t) {
    return std::any_of(s.active.begin(), s.active.end(), [t](const auto& on) { return t >= on[0] && t < on[1]; });
  };
  // What the direct sound must reach at each point of the path: 3 dB over
  // the diffuse field of the sources sounding then, less the array's gain.
  const double quiet = std::pow(10.0, background_db / 10) + std::pow(10.0, self_noise_db / 10);
  std::vector<double> needed_db(path.size());
  for (size_t k = 0; k < path.size(); ++k) {
    double diffuse = quiet;
    for (const auto& s : sources) {
      if (!sounds(s, path[k].t_s)) continue;
      const double power_level = s.level_1m + 10 * std::log10(4 * kPi) - s.directivity_index_db;  // L_w re 1 pW
      diffuse += std::pow(10.0, (power_level + 10 * std::log10(4 / absorption_area_m2)) / 10);
    }
    needed_db[k] = 10 * std::log10(diffuse) + 3.0 - 10 * std::log10(static_cast<double>(microphones));
  }
  std::vector<bool> out;
  for (const auto& s : sources) {
    double run_m = 0, best_m = 0;
    for (size_t k = 1; k < path.size(); ++k) {
      const Point& p = path[k].at;
      bool heard = sounds(s, path[k].t_s);
      for (size_t w = 0; heard && w < walls.size(); ++w)
        if (Crosses(s.at, p, walls[w][0], walls[w][1])) heard = false;
      if (heard) {
        const double r = std::max(0.1, std::hypot(Distance(s.at, p), s.height - array_height));
        const double gain = PatternGain(s.directivity, std::atan2(p[1] - s.at[1], p[0] - s.at[0]) - s.orientation);
        heard = s.level_1m + 20 * std::log10(std::max(1e-3, gain)) - 20 * std::log10(r) >= needed_db[k];
      }
      run_m = heard ? run_m + Distance(path[k - 1].at, p) : 0;
      best_m = std::max(best_m, run_m);
    }
    out.push_back(best_m >= 1.0);
  }
  return out;
}

namespace {

Result<std::string> Attempt(uint64_t seed, const std::string& world_class, Draw& draw) {
  Plan plan = MakePlan(world_class, draw);
  double xmax = 0, ymax = 0;
  for (const Point& p : plan.outer) xmax = std::max(xmax, p[0]), ymax = std::max(ymax, p[1]);

  // Acoustics: one absorption everywhere, from a drawn RT60 (Eyring's
  // formula, which the simulator's late tail decays by).
  const double rt60 = draw.Uniform(0.2, 1.5), ceiling = draw.Uniform(2.5, 4.0);
  const double volume = plan.floor_area * ceiling, surface = 2 * plan.floor_area + plan.wall_length * ceiling;
  const double absorption = std::clamp(1 - std::exp(-0.161 * volume / (rt60 * surface)), 0.02, 0.95);

  json::array walls;
  for (const auto& wall : plan.walls) {
    json::array points;
    for (const Point& p : wall.points) points.push_back(P(p));
    walls.push_back(json::object{{"points", points}, {"closed", wall.closed}, {"thickness", kWallThickness}, {"absorption", absorption}});
  }

  // The path: the loop once or twice, out and back, or a part of it.
  std::vector<Point> path = plan.loop;
  int loops = 1;
  const double style = draw.Uniform(0, 1);
  std::string path_style = "loop";
  if (world_class == "rooms" || style < 0.5) {
    loops = draw.Integer(1, 2);
  } else if (style < 0.75) {
    path_style = "out-and-back";
    path.insert(path.end(), plan.loop.rbegin() + 1, plan.loop.rend());
  } else {
    path_style = "part";
    path.resize(std::max<size_t>(2, plan.loop.size() / 2 + 1));
  }
  const Point start = path.front();
  json::array waypoints;
  for (size_t i = 1; i < path.size(); ++i) waypoints.push_back(P(path[i]));
  if (path_style == "loop") waypoints.push_back(P(start));
  const double heading = std::atan2(path[1][1] - start[1], path[1][0] - start[0]) * 180 / kPi;
  const double speed = draw.Uniform(0.5, 0.8);
  double length = 0;
  for (size_t i = 1; i < path.size(); ++i) length += Distance(path[i - 1], path[i]);
  if (path_style == "loop") length = (length + Distance(path.back(), start)) * loops;
  const double session_s = length / speed;  // the on/off times below are within it

  // Sources.
  json::array sources;
  std::vector<HeardSource> heard;
  std::vector<Point> placed;
  const int count = draw.Integer(1, 6);
  const std::vector<std::string> placements = {"wall", "wall", "corner", "free", "desk"};
  const std::vector<std::string> patterns = {"omni", "cardioid", "supercardioid"};
  const std::vector<std::string> signals = {"white", "pink", "air_conditioner", "computer_fan", "server_rack", "speech_like"};
  for (int k = 0; k < count; ++k) {
    for (int tries = 0; tries < 200; ++tries) {
      const std::string placement = draw.Pick(placements);
      Point at{0, 0};
      double facing = draw.Uniform(-kPi, kPi);
      std::optional<Point> body;
      // No body: on a desk, a third of the free-standing (on a stand the
      // lasers do not see) and half of those against a wall (mounted on it:
      // a vent, a loudspeaker, a wall unit; the other half are machines).
      if (placement != "desk" && !(placement == "free" && draw.Chance(0.3)) && !(placement == "wall" && draw.Chance(0.5)))
        body = Point{draw.Uniform(0.15, 0.5), draw.Uniform(0.15, 0.5)};
      const double half_depth = body ? (*body)[1] / 2 : 0.05;
      if (placement == "wall") {
        const auto& edge = draw.Pick(plan.edges);
        const double t = draw.Uniform(0.15, 0.85), off = kWallThickness / 2 + half_depth + 0.02 + draw.Uniform(0, 0.5);
        at = {edge.a[0] + t * (edge.b[0] - edge.a[0]) + off * edge.inward[0], edge.a[1] + t * (edge.b[1] - edge.a[1]) + off * edge.inward[1]};
        facing = std::atan2(edge.inward[1], edge.inward[0]) + draw.Uniform(-kPi / 4, kPi / 4);
      } else if (placement == "corner") {
        const size_t c = static_cast<size_t>(draw.Integer(0, static_cast<int>(plan.corners.size()) - 1));
        const double off = (kWallThickness / 2 + 0.35) * std::sqrt(2.0) + draw.Uniform(0, 0.3);
        at = {plan.corners[c][0] + off * plan.corner_inward[c][0], plan.corners[c][1] + off * plan.corner_inward[c][1]};
        facing = std::atan2(plan.corner_inward[c][1], plan.corner_inward[c][0]) + draw.Uniform(-kPi / 6, kPi / 6);
      } else {
        at = {draw.Uniform(0, xmax), draw.Uniform(0, ymax)};
      }
      const double reach = body ? std::hypot((*body)[0], (*body)[1]) / 2 : 0.05;
      if (!OnFloor(plan, at, kWallThickness / 2 + reach + 0.01)) continue;
      if (placement == "free" || placement == "desk")
        if (!OnFloor(plan, at, 0.8)) continue;
      if (PathDistance(plan.loop, at) < reach + kRobotRadius + 0.35) continue;
      if (std::any_of(placed.begin(), placed.end(), [&](Point p) { return Distance(p, at) < 1.2; })) continue;
      placed.push_back(at);
      const double level_1m = draw.Uniform(55, 85);
      // When it sounds: [on, off) seconds of the session (off: infinity, written as null).
      constexpr double kNever = std::numeric_limits<double>::infinity();
      std::array<double, 2> on{0, kNever};
      if (draw.Chance(1.0 / 3))  // switched off, or on, half-way through
        on = draw.Chance(0.5) ? std::array<double, 2>{0, session_s / 2} : std::array<double, 2>{session_s / 2, kNever};
      const json::array active{json::array{on[0], on[1] == kNever ? json::value(nullptr) : json::value(on[1])}};
      json::object source{{"id", "S" + std::to_string(k + 1)},
                          {"position", P(at)},
                          {"height", placement == "desk" ? draw.Uniform(0.75, 1.1) : draw.Uniform(0.2, 1.2)},
                          {"orientation_deg", facing * 180 / kPi},
                          {"directivity", draw.Pick(patterns)},
                          {"signal", draw.Pick(signals)},
                          {"level_db", level_1m + 20 * std::log10(1 / 0.05)},
                          {"ref_distance", 0.05},
                          {"body", body ? json::value(P(*body)) : json::value(nullptr)},
                          {"active", active}};
      const std::string pattern(source.at("directivity").as_string());
      Directivity directivity;
      directivity.kind = pattern == "cardioid"        ? Directivity::Kind::kCardioid
                         : pattern == "supercardioid" ? Directivity::Kind::kSupercardioid
                                                      : Directivity::Kind::kOmni;
      heard.push_back({at, source.at("height").to_number<double>(), level_1m, facing, directivity.IndexDb(), pattern, {on}});
      sources.push_back(std::move(source));
      break;
    }
  }
  if (sources.empty()) return Status::Error("no source could be placed");

  // Boxes the lasers see: furniture and machine bodies in the free floor.
  const int boxes = draw.Integer(0, 3);
  for (int b = 0, tries = 0; b < boxes && tries < 100; ++tries) {
    const double w = draw.Uniform(0.4, 1.2), d = draw.Uniform(0.4, 1.2);
    const Point c{draw.Uniform(0, xmax), draw.Uniform(0, ymax)};
    const double reach = std::hypot(w, d) / 2;
    if (!OnFloor(plan, c, reach + 0.3) || PathDistance(plan.loop, c) < reach + kRobotRadius + 0.3) continue;
    if (std::any_of(placed.begin(), placed.end(), [&](Point p) { return Distance(p, c) < reach + 0.6; })) continue;
    placed.push_back(c);
    walls.push_back(json::object{{"points", json::array{P({c[0] - w / 2, c[1] - d / 2}), P({c[0] + w / 2, c[1] - d / 2}),
                                                        P({c[0] + w / 2, c[1] + d / 2}), P({c[0] - w / 2, c[1] + d / 2})}},
                                 {"closed", true}, {"thickness", 0.05}, {"absorption", draw.Uniform(0.05, 0.3)}});
    ++b;
  }

  double min_pitch = 0;
  json::object array = Array(draw, min_pitch);
  const double aliasing_hz = kSpeedOfSound / (2 * min_pitch);
  const double fs = array.at("fs").to_number<double>();
  const double band_max = std::min({5000.0, 0.9 * aliasing_hz, 0.45 * fs});
  const double band_min = std::max(300.0, std::min(1000.0, band_max / 2.5));

  const auto laser = [](const char* name, double x, double yaw) {
    return json::object{{"name", name}, {"pose", json::array{x, 0.0, yaw}}, {"fov_deg", 270}, {"rays", 1080},
                        {"max_range", 30.0}, {"range_noise_std", 0.01}, {"rate_hz", 40}, {"height", 0.3}};
  };
  json::object scenario{
      {"format", "sonomap-scenario/1"},
      {"name", "generated-" + world_class + "-" + std::to_string(seed)},
      {"description", "Drawn by sonomap-agent world --seed " + std::to_string(seed) + " --class " + world_class + ": " +
                          std::to_string(sources.size()) + " sources, RT60 " + std::to_string(rt60).substr(0, 4) +
                          " s (Eyring), path " + path_style},
      {"seed", static_cast<int64_t>(seed % 1000000007)},
      {"world", json::object{{"resolution", 0.05},
                             {"bounds", json::array{json::array{-0.5, -0.5}, json::array{xmax + 0.5, ymax + 0.5}}},
                             {"walls", walls}}},
      {"acoustics", json::object{{"speed_of_sound", kSpeedOfSound},
                                 {"reflection_order", 2},
                                 {"floor_ceiling", json::array{absorption, ceiling, absorption}},
                                 {"background_noise_db", draw.Uniform(35, 50)},
                                 {"background_noise", "pink"}}},
      {"sources", sources},
      {"robot", json::object{{"start", json::array{start[0], start[1], heading}},
                             {"speed", speed},
                             {"path", waypoints},
                             {"loops", loops},
                             {"self_noise_db", draw.Uniform(40, 55)},
                             {"array", array},
                             {"lasers", json::array{laser("front", 0.2, 0.0), laser("back", -0.2, 180.0)}},
                             {"odometry_noise", json::object{{"trans_per_m", 0.02}, {"rot_per_rad", 0.02}, {"rot_per_m", 0.01}}}}},
      {"processing", json::object{{"methods", json::array{"srp", "music"}},
                                  {"window_s", 0.025},
                                  {"hop_s", 0.010},
                                  {"frames_per_scan", 10},
                                  {"band_hz", json::array{band_min, band_max}},
                                  {"azimuths", 360}}}};
  // The label, from the walls (and boxes) and the path as drawn.
  std::vector<std::array<Point, 2>> segments;
  for (const auto& wall : walls) {
    const auto& points = wall.at("points").as_array();
    const bool closed = wall.at("closed").as_bool();
    for (size_t i = 0; i + (closed ? 0 : 1) < points.size(); ++i) {
      const auto& a = points[i].as_array();
      const auto& b = points[(i + 1) % points.size()].as_array();
      segments.push_back({Point{a[0].to_number<double>(), a[1].to_number<double>()},
                          Point{b[0].to_number<double>(), b[1].to_number<double>()}});
    }
  }
  // Where the robot is when, as the simulator will drive it.
  Robot robot;
  robot.start = {start[0], start[1], heading * kPi / 180};
  robot.speed = speed;
  robot.loops = loops;
  for (const auto& w : waypoints) robot.path.emplace_back(w.as_array()[0].to_number<double>(), w.as_array()[1].to_number<double>());
  const std::vector<TimedPoint> driven = DrivenPath(robot);
  const size_t microphones = array.contains("mics") ? static_cast<size_t>(array.at("mics").to_number<int64_t>())
                                                    : array.at("positions").as_array().size();
  // The room constant's Eyring form, S (-ln(1 - a)) / (1 - a): the late tail's steady level.
  const double equivalent_area = surface * -std::log1p(-absorption) / (1 - absorption);
  const auto audible = AudibleSources(heard, segments, driven, array.at("height").to_number<double>(), microphones, equivalent_area,
                               scenario.at("acoustics").at("background_noise_db").to_number<double>(),
                               scenario.at("robot").at("self_noise_db").to_number<double>());
  auto& listed = scenario.at("sources").as_array();
  for (size_t i = 0; i < listed.size(); ++i) listed[i].as_object()["audible"] = static_cast<bool>(audible[i]);
  std::string text = JsonText(scenario);
  auto parsed = ParseScenario(text);  // the validator: drivable, collision-free, every field in range
  if (!parsed.ok()) return parsed.status();
  return text;
}

}  // namespace

const std::vector<std::string>& WorldClasses() {
  static const std::vector<std::string> classes = {"room", "l_shape", "corridor", "rooms"};
  return classes;
}

Result<std::string> GenerateWorld(uint64_t seed, const std::string& world_class) {
  Draw draw(seed);
  std::string chosen = world_class;
  if (chosen.empty()) chosen = draw.Pick(WorldClasses());
  const auto& classes = WorldClasses();
  if (std::find(classes.begin(), classes.end(), chosen) == classes.end())
    return Status::Error("--class: expected room, l_shape, corridor or rooms, got \"" + chosen + "\"");
  std::string last_problem;
  for (int attempt = 0; attempt < 20; ++attempt) {  // a draw the validator refuses is drawn again
    auto made = Attempt(seed, chosen, draw);
    if (made.ok()) return made;
    last_problem = made.message();
  }
  return Status::Error("no valid " + chosen + " world in 20 draws from seed " + std::to_string(seed) + "; the last: " + last_problem);
}

}  // namespace sonomap::sim
