#include "robot_agent/sim/scenario.h"

#include "common/json_reader.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>

namespace sonomap::sim {
namespace {

using Reader = JsonReader;

bool InBounds(const Scenario& s, const Eigen::Vector2d& p) {
  return (p.array() >= s.bounds_min.array()).all() && (p.array() <= s.bounds_max.array()).all();
}

void ReadWorld(Reader& r, const Reader::Object* root, Scenario& s) {
  const Reader::Object* world = r.ObjectAt(r.Field(root, "", "world", true), "world",
                                       {"resolution", "bounds", "walls"});
  s.resolution = r.Number(world, "world", "resolution");
  r.Check(s.resolution >= kMinResolution && s.resolution <= kMaxResolution, "world.resolution",
          "a cell size in [" + NumberText(kMinResolution) + ", " + NumberText(kMaxResolution) + "] m", s.resolution);
  const Reader::Array* bounds = r.ArrayAt(r.Field(world, "world", "bounds", true), "world.bounds");
  if (bounds && bounds->size() != 2) r.Fail("world.bounds", "expected [[xmin, ymin], [xmax, ymax]]");
  if (bounds && bounds->size() == 2) {
    s.bounds_min = r.Point(&(*bounds)[0], "world.bounds[0]");
    s.bounds_max = r.Point(&(*bounds)[1], "world.bounds[1]");
    if (!(s.bounds_min.array() < s.bounds_max.array()).all())
      r.Fail("world.bounds", "expected xmin < xmax and ymin < ymax");
    else if (!r.error()) {
      // Checked before the grid is allocated: width x height cells.
      const Eigen::Vector2d cells = (s.bounds_max - s.bounds_min) / s.resolution;
      if (cells.x() * cells.y() > static_cast<double>(kMaxGridCells))
        r.Fail("world.bounds", "the grid would have " + NumberText(std::ceil(cells.x())) + " x " +
                                   NumberText(std::ceil(cells.y())) + " cells at world.resolution " +
                                   NumberText(s.resolution) + " m; at most " + std::to_string(kMaxGridCells));
    }
  }
  const Reader::Array* walls = r.ArrayAt(r.Field(world, "world", "walls", true), "world.walls");
  for (size_t i = 0; walls && i < walls->size(); ++i) {
    const std::string path = Reader::Index("world.walls", i);
    const Reader::Object* o = r.ObjectAt(&(*walls)[i], path,
        {"points", "closed", "thickness", "height", "absorption", "laser_visible", "acoustic"});
    Wall w;
    w.points = r.Points(r.Field(o, path, "points", true), path + ".points");
    if (o && w.points.size() < 2) r.Fail(path + ".points", "expected at least 2 points");
    for (size_t k = 0; k < w.points.size(); ++k)
      if (!InBounds(s, w.points[k]))
        r.Fail(Reader::Index(path + ".points", k), "outside world.bounds");
    w.closed = r.Bool(o, path, "closed", false);
    w.thickness = r.Number(o, path, "thickness", 0.1);
    r.Check(w.thickness > 0, path + ".thickness", "a positive number", w.thickness);
    w.height = r.OptionalNumber(o, path, "height");
    if (w.height) r.Check(*w.height > 0, path + ".height", "a positive number or null", *w.height);
    w.acoustic = r.Choice<AcousticKind>(r.String(o, path, "acoustic", "opaque"), path + ".acoustic",
                        {{"opaque", AcousticKind::kOpaque},
                         {"transparent", AcousticKind::kTransparent},
                         {"reflective", AcousticKind::kReflective}});
    w.absorption = r.Number(o, path, "absorption", w.acoustic == AcousticKind::kReflective ? 0.02 : 0.3);
    r.Check(w.absorption >= 0 && w.absorption <= 1, path + ".absorption", "a number in [0, 1]", w.absorption);
    w.laser_visible = r.Bool(o, path, "laser_visible", true);
    s.walls.push_back(std::move(w));
  }
}

void ReadAcoustics(Reader& r, const Reader::Object* root, Scenario& s) {
  const Reader::Object* o = r.ObjectAt(r.Field(root, "", "acoustics", false), "acoustics",
      {"speed_of_sound", "reflection_order", "floor_ceiling", "background_noise_db", "background_noise",
       "late_reverberation"});
  Acoustics& a = s.acoustics;
  a.speed_of_sound = r.Number(o, "acoustics", "speed_of_sound", 343.0);
  r.Check(a.speed_of_sound >= 100 && a.speed_of_sound <= 2000, "acoustics.speed_of_sound",
          "a speed in [100, 2000] m/s", a.speed_of_sound);
  a.reflection_order = static_cast<int>(r.Integer(o, "acoustics", "reflection_order", 2, 0, 6));
  const Reader::Value* fc = r.Field(o, "acoustics", "floor_ceiling", false);
  if (fc && !fc->is_null()) {
    const auto v = r.Numbers(fc, "acoustics.floor_ceiling", 3);
    if (v.size() == 3) {
      a.floor_ceiling = FloorCeiling{v[0], v[1], v[2]};
      r.Check(v[0] >= 0 && v[0] <= 1, "acoustics.floor_ceiling[0]", "an absorption in [0, 1]", v[0]);
      r.Check(v[1] > 0, "acoustics.floor_ceiling[1]", "a positive ceiling height", v[1]);
      r.Check(v[2] >= 0 && v[2] <= 1, "acoustics.floor_ceiling[2]", "an absorption in [0, 1]", v[2]);
    }
  }
  // null: none at all (for tests that measure one path exactly).
  const Reader::Value* noise = r.Field(o, "acoustics", "background_noise_db", false);
  if (noise && noise->is_null()) {
    a.background_noise_db = -std::numeric_limits<double>::infinity();
  } else {
    a.background_noise_db = r.Number(o, "acoustics", "background_noise_db", 30.0);
    r.Check(a.background_noise_db >= kMinLevelDb && a.background_noise_db <= kMaxLevelDb,
            "acoustics.background_noise_db", std::string(kLevelRange) + " or null (none)", a.background_noise_db);
  }
  a.background_noise = r.Choice<NoiseColour>(r.String(o, "acoustics", "background_noise", "pink"),
                              "acoustics.background_noise",
                              {{"pink", NoiseColour::kPink}, {"white", NoiseColour::kWhite},
                               {"brown", NoiseColour::kBrown}});
  a.late_reverberation = r.Bool(o, "acoustics", "late_reverberation", true);
}

Directivity ReadDirectivity(Reader& r, const Reader::Value* v, const std::string& path) {
  Directivity d;
  if (!v) return d;
  if (v->is_string()) {
    d.kind = r.Choice<Directivity::Kind>(std::string(v->as_string()), path,
                    {{"omni", Directivity::Kind::kOmni}, {"cardioid", Directivity::Kind::kCardioid},
                     {"supercardioid", Directivity::Kind::kSupercardioid}});
    return d;
  }
  const Reader::Object* o = r.ObjectAt(v, path, {"pattern"});
  if (!o) return d;
  d.kind = Directivity::Kind::kPattern;
  d.pattern = r.Numbers(r.Field(o, path, "pattern", true), path + ".pattern", 0);
  if (d.pattern.empty()) r.Fail(path + ".pattern", "expected at least one gain");
  for (size_t i = 0; i < d.pattern.size(); ++i)
    r.Check(d.pattern[i] >= 0, Reader::Index(path + ".pattern", i), "a gain >= 0", d.pattern[i]);
  return d;
}

Signal ReadSignal(Reader& r, const Reader::Value* v, const std::string& path) {
  Signal sig;
  if (!v) return sig;
  if (v->is_string()) {
    sig.kind = r.Choice<Signal::Kind>(std::string(v->as_string()), path,
                      {{"white", Signal::Kind::kWhite}, {"pink", Signal::Kind::kPink},
                       {"brown", Signal::Kind::kBrown}, {"air_conditioner", Signal::Kind::kAirConditioner},
                       {"computer_fan", Signal::Kind::kComputerFan}, {"server_rack", Signal::Kind::kServerRack},
                       {"speech_like", Signal::Kind::kSpeechLike}, {"impulse", Signal::Kind::kImpulse}});
    return sig;
  }
  const Reader::Object* o = r.ObjectAt(v, path, {"wav"});
  sig.kind = Signal::Kind::kWav;
  sig.wav_path = r.String(o, path, "wav");
  return sig;
}

void ReadSources(Reader& r, const Reader::Object* root, Scenario& s) {
  const Reader::Array* sources = r.ArrayAt(r.Field(root, "", "sources", true), "sources");
  std::set<std::string> ids;
  for (size_t i = 0; sources && i < sources->size(); ++i) {
    const std::string path = Reader::Index("sources", i);
    const Reader::Object* o = r.ObjectAt(&(*sources)[i], path,
        {"id", "position", "height", "orientation_deg", "directivity", "signal", "level_db",
         "ref_distance", "body", "active", "audible"});
    Source src;
    src.id = r.String(o, path, "id", "S" + std::to_string(i + 1));
    if (!ids.insert(src.id).second) r.Fail(path + ".id", "duplicate id \"" + src.id + "\"");
    src.position = r.Point(r.Field(o, path, "position", true), path + ".position");
    if (o && !InBounds(s, src.position)) r.Fail(path + ".position", "outside world.bounds");
    src.height = r.Number(o, path, "height", 0.5);
    r.Check(src.height >= 0, path + ".height", "a height >= 0", src.height);
    const double orientation_deg = r.Number(o, path, "orientation_deg", 0.0);
    r.Check(std::abs(orientation_deg) <= 360, path + ".orientation_deg", "degrees in [-360, 360]", orientation_deg);
    src.orientation = DegToRad(orientation_deg);
    src.directivity = ReadDirectivity(r, r.Field(o, path, "directivity", false), path + ".directivity");
    src.signal = ReadSignal(r, r.Field(o, path, "signal", true), path + ".signal");
    src.level_db = r.Number(o, path, "level_db");
    r.Check(src.level_db >= kMinLevelDb && src.level_db <= kMaxLevelDb, path + ".level_db", kLevelRange, src.level_db);
    src.ref_distance = r.Number(o, path, "ref_distance", 1.0);
    r.Check(src.ref_distance > 0, path + ".ref_distance", "a positive distance", src.ref_distance);
    const Reader::Value* body = r.Field(o, path, "body", false);
    if (body && !body->is_null()) {
      src.body = r.Point(body, path + ".body");
      if (!(src.body->array() > 0).all()) r.Fail(path + ".body", "expected a positive [w, d]");
    }
    if (const Reader::Value* audible = r.Field(o, path, "audible", false); audible && !audible->is_null())
      src.audible = r.Bool(o, path, "audible", true);
    const Reader::Value* active = r.Field(o, path, "active", false);
    if (!active) src.active = {ActiveInterval{}};
    if (const Reader::Array* a = r.ArrayAt(active, path + ".active")) {
      for (size_t k = 0; k < a->size(); ++k) {
        const std::string ipath = Reader::Index(path + ".active", k);
        const Reader::Array* pair = r.ArrayAt(&(*a)[k], ipath);
        if (!pair) continue;
        if (pair->size() != 2) {
          r.Fail(ipath, "expected [t_start, t_end or null], got " + Reader::Describe((*a)[k]));
          continue;
        }
        ActiveInterval iv;
        iv.start_s = r.Number((*pair)[0], ipath + "[0]");
        if (!(*pair)[1].is_null()) iv.end_s = r.Number((*pair)[1], ipath + "[1]");
        if (iv.end_s) r.Check(*iv.end_s > iv.start_s, ipath + "[1]", "an end after the start", *iv.end_s);
        src.active.push_back(iv);
      }
    }
    s.sources.push_back(std::move(src));
  }
}

void ReadArray(Reader& r, const Reader::Object* robot, Scenario& s) {
  const Reader::Object* o = r.ObjectAt(r.Field(robot, "robot", "array", true), "robot.array",
      {"type", "mics", "diameter", "center_mic", "height", "fs", "positions"});
  const std::string p = "robot.array";
  sensor::ArrayGeometry& a = s.robot.array;
  a.sample_rate_hz = r.Number(o, p, "fs");
  r.Check(a.sample_rate_hz >= 1000 && a.sample_rate_hz <= 384000, p + ".fs", "a sampling rate in [1000, 384000] Hz",
          a.sample_rate_hz);
  const std::string type = r.String(o, p, "type", "circular");
  const double height = r.Number(o, p, "height", 0.5);
  if (type == "circular") {
    const long long mics = r.Integer(o, p, "mics", std::nullopt, 1, sensor::kMaxMicrophones);
    const double diameter = r.Number(o, p, "diameter");
    r.Check(diameter >= 0.01 && diameter <= 2 * sensor::kMaxArrayRadius, p + ".diameter",
            "a diameter in [0.01, " + NumberText(2 * sensor::kMaxArrayRadius) + "] m (a robot's array)", diameter);
    if (r.error()) return;
    for (long long i = 0; i < mics; ++i) {
      const double phi = kTwoPi * static_cast<double>(i) / static_cast<double>(mics);
      a.microphones.emplace_back(diameter / 2 * std::cos(phi), diameter / 2 * std::sin(phi), height);
    }
    if (r.Bool(o, p, "center_mic", false)) a.microphones.emplace_back(0.0, 0.0, height);
    const Reader::Value* pos = r.Field(o, p, "positions", false);
    if (pos && !pos->is_null()) r.Fail(p + ".positions", "only with \"type\": \"positions\"");
  } else if (type == "positions") {
    const Reader::Array* list = r.ArrayAt(r.Field(o, p, "positions", true), p + ".positions");
    for (size_t i = 0; list && i < list->size(); ++i) {
      const auto v = r.Numbers(&(*list)[i], Reader::Index(p + ".positions", i), 3);
      a.microphones.emplace_back(v[0], v[1], v[2]);
    }
    if (list && (list->empty() || list->size() > static_cast<size_t>(sensor::kMaxMicrophones)))
      r.Fail(p + ".positions", "expected 1 to " + std::to_string(sensor::kMaxMicrophones) + " microphones");
  } else {
    r.Fail(p + ".type", "expected one of circular, positions, got \"" + type + "\"");
  }
  // The layout every array has (distinct microphones, a robot's size), as a
  // Hello and a recording's meta.json are checked. One microphone is a
  // world to simulate; the agent's direction finding needs two.
  if (!r.error()) r.Fail(a.ValidateLayout(p + "."));
}

void ReadRobot(Reader& r, const Reader::Object* root, Scenario& s) {
  const Reader::Object* o = r.ObjectAt(r.Field(root, "", "robot", true), "robot",
      {"start", "speed", "path", "loops", "self_noise_db", "radius", "array", "lasers", "odometry_noise"});
  Robot& robot = s.robot;
  const auto start = r.Numbers(r.Field(o, "robot", "start", true), "robot.start", 3);
  robot.start = {start[0], start[1], WrapAngle(DegToRad(start[2]))};
  if (o && !InBounds(s, robot.start.translation())) r.Fail("robot.start", "outside world.bounds");
  robot.speed = r.Number(o, "robot", "speed");
  r.Check(robot.speed > 0 && robot.speed <= 5, "robot.speed", "a speed in (0, 5] m/s", robot.speed);
  robot.path = r.Points(r.Field(o, "robot", "path", true), "robot.path");
  if (o && robot.path.empty()) r.Fail("robot.path", "expected at least one waypoint");
  for (size_t i = 0; i < robot.path.size(); ++i)
    if (!InBounds(s, robot.path[i])) r.Fail(Reader::Index("robot.path", i), "outside world.bounds");
  robot.loops = static_cast<int>(r.Integer(o, "robot", "loops", 1, 1, 1000));
  robot.self_noise_db = r.Number(o, "robot", "self_noise_db", 0.0);
  r.Check(robot.self_noise_db >= 0 && robot.self_noise_db <= kMaxLevelDb, "robot.self_noise_db",
          "a level in [0, 150] dB SPL (0 = none)", robot.self_noise_db);
  robot.radius = r.Number(o, "robot", "radius", 0.2);
  r.Check(robot.radius >= 0 && robot.radius <= 5, "robot.radius", "a radius in [0, 5] m", robot.radius);
  ReadArray(r, o, s);

  const Reader::Array* lasers = r.ArrayAt(r.Field(o, "robot", "lasers", false), "robot.lasers");
  std::set<std::string> names;
  for (size_t i = 0; lasers && i < lasers->size(); ++i) {
    const std::string p = Reader::Index("robot.lasers", i);
    const Reader::Object* l = r.ObjectAt(&(*lasers)[i], p,
        {"name", "pose", "fov_deg", "rays", "max_range", "range_noise_std", "rate_hz", "height"});
    sensor::LaserMounting laser;
    laser.name = r.String(l, p, "name");
    if (l && (laser.name.empty() || laser.name.find_first_not_of("abcdefghijklmnopqrstuvwxyz0123456789_-") !=
                                        std::string::npos))
      r.Fail(p + ".name", "expected a name of [a-z0-9_-], got \"" + laser.name + "\"");
    if (!names.insert(laser.name).second) r.Fail(p + ".name", "duplicate name \"" + laser.name + "\"");
    const auto pose = r.Numbers(r.Field(l, p, "pose", false), p + ".pose", 3);
    laser.pose = {pose[0], pose[1], WrapAngle(DegToRad(pose[2]))};
    const double fov_deg = r.Number(l, p, "fov_deg", 270.0);
    r.Check(fov_deg > 0 && fov_deg <= 360, p + ".fov_deg", "a field of view in (0, 360]", fov_deg);
    laser.fov = DegToRad(fov_deg);
    laser.rays = static_cast<int>(r.Integer(l, p, "rays", 1080, 1, sensor::kMaxLaserRays));
    laser.max_range = r.Number(l, p, "max_range", 30.0);
    r.Check(laser.max_range > 0 && laser.max_range <= sensor::kMaxLaserRange, p + ".max_range",
            "a range in (0, " + NumberText(sensor::kMaxLaserRange) + "] m", laser.max_range);
    laser.range_noise_std = r.Number(l, p, "range_noise_std", 0.01);
    r.Check(laser.range_noise_std >= 0, p + ".range_noise_std", "a std >= 0", laser.range_noise_std);
    laser.rate_hz = r.Number(l, p, "rate_hz", 40.0);
    r.Check(laser.rate_hz > 0 && laser.rate_hz <= 1000, p + ".rate_hz", "a rate in (0, 1000] Hz", laser.rate_hz);
    laser.height = r.Number(l, p, "height", 0.3);
    r.Check(laser.height >= 0, p + ".height", "a height >= 0", laser.height);
    robot.lasers.push_back(std::move(laser));
  }
  const Reader::Object* n = r.ObjectAt(r.Field(o, "robot", "odometry_noise", false), "robot.odometry_noise",
                                   {"trans_per_m", "rot_per_rad", "rot_per_m"});
  robot.odometry_noise.trans_per_m = r.Number(n, "robot.odometry_noise", "trans_per_m", 0.0);
  robot.odometry_noise.rot_per_rad = r.Number(n, "robot.odometry_noise", "rot_per_rad", 0.0);
  robot.odometry_noise.rot_per_m = r.Number(n, "robot.odometry_noise", "rot_per_m", 0.0);
  for (double v : {robot.odometry_noise.trans_per_m, robot.odometry_noise.rot_per_rad,
                   robot.odometry_noise.rot_per_m})
    r.Check(v >= 0, "robot.odometry_noise", "noise figures >= 0", v);
}

double PointSegmentDistance(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (p - (a + t * ab)).norm();
}

double Cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }

double SegmentDistance(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c,
                       const Eigen::Vector2d& d) {
  const double d1 = Cross(b - a, c - a), d2 = Cross(b - a, d - a);
  const double d3 = Cross(d - c, a - c), d4 = Cross(d - c, b - c);
  if (((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0))) return 0.0;
  return std::min({PointSegmentDistance(a, c, d), PointSegmentDistance(b, c, d), PointSegmentDistance(c, a, b),
                   PointSegmentDistance(d, a, b)});
}

// A straight piece of something solid, with the half-width it occupies.
struct SolidSegment {
  Eigen::Vector2d a, b;
  double half_width;
  std::string what;  // "world.walls[3] (segment 1)" or "sources[0].body"
};

std::vector<SolidSegment> SolidSegments(const Scenario& s) {
  std::vector<SolidSegment> out;
  for (size_t i = 0; i < s.walls.size(); ++i) {
    const Wall& w = s.walls[i];
    const size_t n = w.points.size();
    for (size_t k = 0; k + 1 < n + (w.closed ? 1 : 0); ++k)
      out.push_back({w.points[k], w.points[(k + 1) % n], w.thickness / 2,
                     "world.walls[" + std::to_string(i) + "] (segment " + std::to_string(k) + ")"});
  }
  for (size_t i = 0; i < s.sources.size(); ++i) {
    const Source& src = s.sources[i];
    if (!src.body) continue;
    const Eigen::Vector2d axis(std::cos(src.orientation), std::sin(src.orientation));
    const Eigen::Vector2d side(-axis.y(), axis.x());
    const Eigen::Vector2d hd = axis * src.body->y() / 2, hw = side * src.body->x() / 2;
    const Eigen::Vector2d c[4] = {src.position - hd - hw, src.position + hd - hw, src.position + hd + hw,
                                  src.position - hd + hw};
    for (int k = 0; k < 4; ++k)
      out.push_back({c[k], c[(k + 1) % 4], 0.0, "sources[" + std::to_string(i) + "].body"});
  }
  return out;
}

// The robot's legs: start -> path[0] -> ... and, with loops, back to path[0].
Status CheckDrivable(const Scenario& s) {
  const Robot& robot = s.robot;
  struct Leg {
    Eigen::Vector2d from, to;
    std::string what;
  };
  std::vector<Leg> legs;
  legs.push_back({robot.start.translation(), robot.start.translation(), "robot.start"});
  Eigen::Vector2d at = robot.start.translation();
  std::string at_name = "robot.start";
  for (size_t i = 0; i < robot.path.size(); ++i) {
    const std::string name = "robot.path[" + std::to_string(i) + "]";
    legs.push_back({at, robot.path[i], "the leg " + at_name + " -> " + name});
    at = robot.path[i];
    at_name = name;
  }
  if (robot.loops > 1 && robot.path.size() > 1)
    legs.push_back({at, robot.path.front(), "the leg " + at_name + " -> robot.path[0] (loops)"});
  constexpr double kTolerance = 1e-6;  // metres: touching is allowed
  const std::vector<SolidSegment> solids = SolidSegments(s);
  for (const SolidSegment& solid : solids) {
    for (const Leg& leg : legs) {
      const double clearance = SegmentDistance(leg.from, leg.to, solid.a, solid.b) - solid.half_width;
      if (clearance < robot.radius - kTolerance) {
        char buf[160];
        std::snprintf(buf, sizeof buf, " comes within %.3f m of %s; the robot needs robot.radius = %.3f m",
                      std::max(0.0, clearance), solid.what.c_str(), robot.radius);
        return Status::Error(leg.what + buf);
      }
    }
  }
  for (size_t i = 0; i < s.sources.size(); ++i)
    for (const SolidSegment& solid : solids)
      if (solid.half_width > 0 &&
          PointSegmentDistance(s.sources[i].position, solid.a, solid.b) < solid.half_width - kTolerance)
        return Status::Error("sources[" + std::to_string(i) + "].position: inside " + solid.what);
  return OkStatus();
}

void ReadProcessing(Reader& r, const Reader::Object* root, Scenario& s) {
  sensor::ProcessingOptions defaults;
  defaults.speed_of_sound = s.acoustics.speed_of_sound;
  if (r.error()) return;  // the array it is checked against may be incomplete
  s.processing = sensor::ReadProcessingOptions(r, r.Field(root, "", "processing", false), "processing",
                                               s.robot.array, defaults);
}

}  // namespace

double Directivity::IndexDb() const {
  constexpr int kSteps = 720;
  double mean_square = 0;
  for (int i = 0; i < kSteps; ++i) {
    const double g = Gain(kTwoPi * (i + 0.5) / kSteps);
    mean_square += g * g / kSteps;
  }
  return -10 * std::log10(mean_square);
}

double Directivity::Gain(double angle_from_axis) const {
  const double c = std::cos(angle_from_axis);
  switch (kind) {
    case Kind::kOmni: return 1.0;
    case Kind::kCardioid: return 0.5 * (1.0 + c);
    case Kind::kSupercardioid: return std::abs(0.366 + 0.634 * c);  // first-order, max front/back ratio
    case Kind::kPattern: {
      const double u = WrapAnglePositive(angle_from_axis) / kTwoPi * static_cast<double>(pattern.size());
      const size_t i = static_cast<size_t>(u) % pattern.size();
      const double f = u - std::floor(u);
      return (1 - f) * pattern[i] + f * pattern[(i + 1) % pattern.size()];
    }
  }
  return 1.0;
}

bool Source::ActiveAt(double t_s) const {
  for (const auto& iv : active)
    if (t_s >= iv.start_s && (!iv.end_s || t_s < *iv.end_s)) return true;
  return false;
}

Result<Scenario> ParseScenario(const std::string& json_text, const std::string& file_path) {
  auto parsed = ParseJson(json_text);
  if (!parsed.ok()) return parsed.status();
  const Reader::Value& root_value = *parsed;

  Reader r;
  const Reader::Object* root = r.ObjectAt(&root_value, "",
      {"format", "name", "description", "seed", "duration_s", "world", "acoustics", "sources", "robot",
       "processing"});
  if (r.error()) return Status::Error(*r.error());
  Scenario s;
  s.file_path = file_path;
  const std::string format = r.String(root, "", "format");
  if (!r.error() && format != "sonomap-scenario/1")
    r.Fail("format", "expected \"sonomap-scenario/1\", got \"" + format + "\"");
  s.name = r.String(root, "", "name");
  s.description = r.String(root, "", "description", "");
  s.seed = static_cast<uint64_t>(r.Integer(root, "", "seed", 0, 0, std::numeric_limits<int64_t>::max()));
  s.duration_s = r.OptionalNumber(root, "", "duration_s");
  if (s.duration_s) r.Check(*s.duration_s > 0, "duration_s", "a positive duration or null", *s.duration_s);
  ReadWorld(r, root, s);
  ReadAcoustics(r, root, s);
  ReadSources(r, root, s);
  ReadRobot(r, root, s);
  ReadProcessing(r, root, s);
  if (r.error()) return Status::Error(*r.error());

  if (s.acoustics.floor_ceiling) {
    const double ceiling = s.acoustics.floor_ceiling->ceiling_height;
    for (size_t i = 0; i < s.sources.size(); ++i)
      if (s.sources[i].height >= ceiling)
        return Status::Error("sources[" + std::to_string(i) + "].height: above the ceiling");
    for (const auto& m : s.robot.array.microphones)
      if (m.z() <= 0 || m.z() >= ceiling) return Status::Error("robot.array: microphones must be between floor and ceiling");
  }
  SONOMAP_RETURN_IF_ERROR(CheckDrivable(s));
  return s;
}

Result<Scenario> LoadScenario(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) return Status::Error(path + ": a folder; expected a scenario file (.json)");
  std::ifstream file(path);
  if (!file) return Status::Error(path + ": cannot open");
  std::stringstream text;
  text << file.rdbuf();
  const std::filesystem::path absolute = std::filesystem::absolute(path, ec);
  auto s = ParseScenario(text.str(), ec ? path : absolute.string());
  if (!s.ok()) return s.status().WithContext(path);
  return s;
}

}  // namespace sonomap::sim
