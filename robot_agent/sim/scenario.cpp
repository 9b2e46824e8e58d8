#include "robot_agent/sim/scenario.h"

#include <boost/json.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

namespace sonomap::sim {
namespace {

namespace json = boost::json;

std::string Describe(const json::value& v) {
  std::string s = json::serialize(v);
  if (s.size() > 40) s = s.substr(0, 37) + "...";
  return s;
}

// Reads typed values out of a JSON tree. The first error wins and is kept
// with its key path; later reads return defaults, so the parsing code stays a
// straight list of fields and the caller checks error() once.
class Reader {
 public:
  const std::optional<std::string>& error() const { return error_; }

  void Fail(const std::string& path, const std::string& what) {
    if (!error_) error_ = path + ": " + what;
  }
  void Expect(bool ok, const std::string& path, const std::string& what, const json::value& v) {
    if (!ok) Fail(path, "expected " + what + ", got " + Describe(v));
  }

  // An object at `path`, refusing keys not in `allowed`.
  const json::object* Object(const json::value* v, const std::string& path,
                             std::initializer_list<const char*> allowed) {
    if (!v) return nullptr;
    if (!v->is_object()) {
      Fail(path.empty() ? "(top level)" : path, "expected an object, got " + Describe(*v));
      return nullptr;
    }
    const std::set<std::string> keys(allowed.begin(), allowed.end());
    for (const auto& kv : v->as_object())
      if (!keys.count(std::string(kv.key()))) Fail(Join(path, kv.key()), "unknown key");
    return &v->as_object();
  }

  static std::string Join(const std::string& path, std::string_view key) {
    return path.empty() ? std::string(key) : path + "." + std::string(key);
  }
  static std::string Index(const std::string& path, size_t i) {
    return path + "[" + std::to_string(i) + "]";
  }

  // The value under `key`, or null when absent; `required` makes absence an error.
  const json::value* Field(const json::object* o, const std::string& path, const char* key,
                           bool required) {
    if (!o) return nullptr;
    const auto it = o->find(key);
    if (it == o->end()) {
      if (required) Fail(Join(path, key), "missing");
      return nullptr;
    }
    return &it->value();
  }

  double Number(const json::value& v, const std::string& path) {
    if (v.is_double()) return v.as_double();
    if (v.is_int64()) return static_cast<double>(v.as_int64());
    if (v.is_uint64()) return static_cast<double>(v.as_uint64());
    Fail(path, "expected a number, got " + Describe(v));
    return 0.0;
  }
  double Number(const json::object* o, const std::string& path, const char* key,
                std::optional<double> fallback = std::nullopt) {
    const json::value* v = Field(o, path, key, !fallback.has_value());
    return v ? Number(*v, Join(path, key)) : fallback.value_or(0.0);
  }
  // A number or null; absent = `fallback`.
  std::optional<double> OptionalNumber(const json::object* o, const std::string& path, const char* key,
                                       std::optional<double> fallback = std::nullopt) {
    const json::value* v = Field(o, path, key, false);
    if (!v) return fallback;
    if (v->is_null()) return std::nullopt;
    return Number(*v, Join(path, key));
  }
  long long Integer(const json::object* o, const std::string& path, const char* key,
                    std::optional<long long> fallback = std::nullopt) {
    const json::value* v = Field(o, path, key, !fallback.has_value());
    if (!v) return fallback.value_or(0);
    if (v->is_int64()) return v->as_int64();
    if (v->is_uint64() && v->as_uint64() <= uint64_t{1} << 62) return static_cast<long long>(v->as_uint64());
    Fail(Join(path, key), "expected an integer, got " + Describe(*v));
    return 0;
  }
  bool Bool(const json::object* o, const std::string& path, const char* key, bool fallback) {
    const json::value* v = Field(o, path, key, false);
    if (!v) return fallback;
    if (v->is_bool()) return v->as_bool();
    Fail(Join(path, key), "expected true or false, got " + Describe(*v));
    return fallback;
  }
  std::string String(const json::object* o, const std::string& path, const char* key,
                     std::optional<std::string> fallback = std::nullopt) {
    const json::value* v = Field(o, path, key, !fallback.has_value());
    if (!v) return fallback.value_or("");
    if (v->is_string()) return std::string(v->as_string());
    Fail(Join(path, key), "expected a string, got " + Describe(*v));
    return "";
  }
  const json::array* Array(const json::value* v, const std::string& path) {
    if (!v) return nullptr;
    if (!v->is_array()) {
      Fail(path, "expected a list, got " + Describe(*v));
      return nullptr;
    }
    return &v->as_array();
  }
  // A list of exactly n numbers (n = 0: any length).
  std::vector<double> Numbers(const json::value* v, const std::string& path, size_t n) {
    std::vector<double> out;
    const json::array* a = Array(v, path);
    if (!a) return std::vector<double>(n, 0.0);
    if (n && a->size() != n) {
      Fail(path, "expected " + std::to_string(n) + " numbers, got " + Describe(*v));
      return std::vector<double>(n, 0.0);
    }
    for (size_t i = 0; i < a->size(); ++i) out.push_back(Number((*a)[i], Index(path, i)));
    return out;
  }
  Eigen::Vector2d Point(const json::value* v, const std::string& path) {
    const auto p = Numbers(v, path, 2);
    return p.size() == 2 ? Eigen::Vector2d(p[0], p[1]) : Eigen::Vector2d::Zero();
  }
  std::vector<Eigen::Vector2d> Points(const json::value* v, const std::string& path) {
    std::vector<Eigen::Vector2d> out;
    if (const json::array* a = Array(v, path))
      for (size_t i = 0; i < a->size(); ++i) out.push_back(Point(&(*a)[i], Index(path, i)));
    return out;
  }

  // Range checks; `what` reads as "expected <what>".
  void Check(bool ok, const std::string& path, const std::string& what, double value) {
    if (!ok) {
      std::ostringstream s;
      s << value;
      Fail(path, "expected " + what + ", got " + s.str());
    }
  }

 private:
  std::optional<std::string> error_;
};

template <typename Enum>
Enum Choice(Reader& r, const std::string& value, const std::string& path,
            std::initializer_list<std::pair<const char*, Enum>> choices) {
  std::string names;
  for (const auto& [name, e] : choices) {
    if (value == name) return e;
    names += (names.empty() ? "" : ", ") + std::string(name);
  }
  r.Fail(path, "expected one of " + names + ", got \"" + value + "\"");
  return choices.begin()->second;
}

bool InBounds(const Scenario& s, const Eigen::Vector2d& p) {
  return (p.array() >= s.bounds_min.array()).all() && (p.array() <= s.bounds_max.array()).all();
}

void ReadWorld(Reader& r, const json::object* root, Scenario& s) {
  const json::object* world = r.Object(r.Field(root, "", "world", true), "world",
                                       {"resolution", "bounds", "walls"});
  s.resolution = r.Number(world, "world", "resolution");
  r.Check(s.resolution > 0, "world.resolution", "a positive number", s.resolution);
  const json::array* bounds = r.Array(r.Field(world, "world", "bounds", true), "world.bounds");
  if (bounds && bounds->size() != 2) r.Fail("world.bounds", "expected [[xmin, ymin], [xmax, ymax]]");
  if (bounds && bounds->size() == 2) {
    s.bounds_min = r.Point(&(*bounds)[0], "world.bounds[0]");
    s.bounds_max = r.Point(&(*bounds)[1], "world.bounds[1]");
    if (!(s.bounds_min.array() < s.bounds_max.array()).all())
      r.Fail("world.bounds", "expected xmin < xmax and ymin < ymax");
  }
  const json::array* walls = r.Array(r.Field(world, "world", "walls", true), "world.walls");
  for (size_t i = 0; walls && i < walls->size(); ++i) {
    const std::string path = Reader::Index("world.walls", i);
    const json::object* o = r.Object(&(*walls)[i], path,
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
    w.acoustic = Choice<AcousticKind>(r, r.String(o, path, "acoustic", "opaque"), path + ".acoustic",
                        {{"opaque", AcousticKind::kOpaque},
                         {"transparent", AcousticKind::kTransparent},
                         {"reflective", AcousticKind::kReflective}});
    w.absorption = r.Number(o, path, "absorption", w.acoustic == AcousticKind::kReflective ? 0.02 : 0.3);
    r.Check(w.absorption >= 0 && w.absorption <= 1, path + ".absorption", "a number in [0, 1]", w.absorption);
    w.laser_visible = r.Bool(o, path, "laser_visible", true);
    s.walls.push_back(std::move(w));
  }
}

void ReadAcoustics(Reader& r, const json::object* root, Scenario& s) {
  const json::object* o = r.Object(r.Field(root, "", "acoustics", false), "acoustics",
      {"speed_of_sound", "reflection_order", "floor_ceiling", "background_noise_db", "background_noise"});
  Acoustics& a = s.acoustics;
  a.speed_of_sound = r.Number(o, "acoustics", "speed_of_sound", 343.0);
  r.Check(a.speed_of_sound > 0, "acoustics.speed_of_sound", "a positive number", a.speed_of_sound);
  a.reflection_order = static_cast<int>(r.Integer(o, "acoustics", "reflection_order", 2));
  r.Check(a.reflection_order >= 0 && a.reflection_order <= 6, "acoustics.reflection_order",
          "an integer in [0, 6]", a.reflection_order);
  const json::value* fc = r.Field(o, "acoustics", "floor_ceiling", false);
  if (fc && !fc->is_null()) {
    const auto v = r.Numbers(fc, "acoustics.floor_ceiling", 3);
    if (v.size() == 3) {
      a.floor_ceiling = FloorCeiling{v[0], v[1], v[2]};
      r.Check(v[0] >= 0 && v[0] <= 1, "acoustics.floor_ceiling[0]", "an absorption in [0, 1]", v[0]);
      r.Check(v[1] > 0, "acoustics.floor_ceiling[1]", "a positive ceiling height", v[1]);
      r.Check(v[2] >= 0 && v[2] <= 1, "acoustics.floor_ceiling[2]", "an absorption in [0, 1]", v[2]);
    }
  }
  a.background_noise_db = r.Number(o, "acoustics", "background_noise_db", 30.0);
  a.background_noise = Choice<NoiseColour>(r, r.String(o, "acoustics", "background_noise", "pink"),
                              "acoustics.background_noise",
                              {{"pink", NoiseColour::kPink}, {"white", NoiseColour::kWhite},
                               {"brown", NoiseColour::kBrown}});
}

Directivity ReadDirectivity(Reader& r, const json::value* v, const std::string& path) {
  Directivity d;
  if (!v) return d;
  if (v->is_string()) {
    d.kind = Choice<Directivity::Kind>(r, std::string(v->as_string()), path,
                    {{"omni", Directivity::Kind::kOmni}, {"cardioid", Directivity::Kind::kCardioid},
                     {"supercardioid", Directivity::Kind::kSupercardioid}});
    return d;
  }
  const json::object* o = r.Object(v, path, {"pattern"});
  if (!o) return d;
  d.kind = Directivity::Kind::kPattern;
  d.pattern = r.Numbers(r.Field(o, path, "pattern", true), path + ".pattern", 0);
  if (d.pattern.empty()) r.Fail(path + ".pattern", "expected at least one gain");
  for (size_t i = 0; i < d.pattern.size(); ++i)
    r.Check(d.pattern[i] >= 0, Reader::Index(path + ".pattern", i), "a gain >= 0", d.pattern[i]);
  return d;
}

Signal ReadSignal(Reader& r, const json::value* v, const std::string& path) {
  Signal sig;
  if (!v) return sig;
  if (v->is_string()) {
    sig.kind = Choice<Signal::Kind>(r, std::string(v->as_string()), path,
                      {{"white", Signal::Kind::kWhite}, {"pink", Signal::Kind::kPink},
                       {"brown", Signal::Kind::kBrown}, {"air_conditioner", Signal::Kind::kAirConditioner},
                       {"computer_fan", Signal::Kind::kComputerFan}, {"server_rack", Signal::Kind::kServerRack},
                       {"speech_like", Signal::Kind::kSpeechLike}});
    return sig;
  }
  const json::object* o = r.Object(v, path, {"wav"});
  sig.kind = Signal::Kind::kWav;
  sig.wav_path = r.String(o, path, "wav");
  return sig;
}

void ReadSources(Reader& r, const json::object* root, Scenario& s) {
  const json::array* sources = r.Array(r.Field(root, "", "sources", true), "sources");
  std::set<std::string> ids;
  for (size_t i = 0; sources && i < sources->size(); ++i) {
    const std::string path = Reader::Index("sources", i);
    const json::object* o = r.Object(&(*sources)[i], path,
        {"id", "position", "height", "orientation_deg", "directivity", "signal", "level_db",
         "ref_distance", "body", "active"});
    Source src;
    src.id = r.String(o, path, "id", "S" + std::to_string(i + 1));
    if (!ids.insert(src.id).second) r.Fail(path + ".id", "duplicate id \"" + src.id + "\"");
    src.position = r.Point(r.Field(o, path, "position", true), path + ".position");
    if (o && !InBounds(s, src.position)) r.Fail(path + ".position", "outside world.bounds");
    src.height = r.Number(o, path, "height", 0.5);
    r.Check(src.height >= 0, path + ".height", "a height >= 0", src.height);
    src.orientation = DegToRad(r.Number(o, path, "orientation_deg", 0.0));
    src.directivity = ReadDirectivity(r, r.Field(o, path, "directivity", false), path + ".directivity");
    src.signal = ReadSignal(r, r.Field(o, path, "signal", true), path + ".signal");
    src.level_db = r.Number(o, path, "level_db");
    r.Check(src.level_db > -20 && src.level_db < 160, path + ".level_db", "a level in (-20, 160) dB SPL", src.level_db);
    src.ref_distance = r.Number(o, path, "ref_distance", 1.0);
    r.Check(src.ref_distance > 0, path + ".ref_distance", "a positive distance", src.ref_distance);
    const json::value* body = r.Field(o, path, "body", false);
    if (body && !body->is_null()) {
      src.body = r.Point(body, path + ".body");
      if (!(src.body->array() > 0).all()) r.Fail(path + ".body", "expected a positive [w, d]");
    }
    const json::value* active = r.Field(o, path, "active", false);
    if (!active) src.active = {ActiveInterval{}};
    if (const json::array* a = r.Array(active, path + ".active")) {
      for (size_t k = 0; k < a->size(); ++k) {
        const std::string ipath = Reader::Index(path + ".active", k);
        const json::array* pair = r.Array(&(*a)[k], ipath);
        if (!pair) continue;
        if (pair->size() != 2) {
          r.Fail(ipath, "expected [t_start, t_end or null], got " + Describe((*a)[k]));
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

void ReadArray(Reader& r, const json::object* robot, Scenario& s) {
  const json::object* o = r.Object(r.Field(robot, "robot", "array", true), "robot.array",
      {"type", "mics", "diameter", "center_mic", "height", "fs", "positions"});
  const std::string p = "robot.array";
  MicrophoneArray& a = s.robot.array;
  a.fs = r.Number(o, p, "fs");
  r.Check(a.fs >= 1000 && a.fs <= 384000, p + ".fs", "a sampling rate in [1000, 384000] Hz", a.fs);
  const std::string type = r.String(o, p, "type", "circular");
  const double height = r.Number(o, p, "height", 0.5);
  if (type == "circular") {
    const long long mics = r.Integer(o, p, "mics");
    r.Check(mics >= 1 && mics <= 256, p + ".mics", "an integer in [1, 256]", static_cast<double>(mics));
    const double diameter = r.Number(o, p, "diameter");
    r.Check(diameter > 0, p + ".diameter", "a positive diameter", diameter);
    if (r.error()) return;
    for (long long i = 0; i < mics; ++i) {
      const double phi = kTwoPi * static_cast<double>(i) / static_cast<double>(mics);
      a.positions.emplace_back(diameter / 2 * std::cos(phi), diameter / 2 * std::sin(phi), height);
    }
    if (r.Bool(o, p, "center_mic", false)) a.positions.emplace_back(0.0, 0.0, height);
    const json::value* pos = r.Field(o, p, "positions", false);
    if (pos && !pos->is_null()) r.Fail(p + ".positions", "only with \"type\": \"positions\"");
  } else if (type == "positions") {
    const json::array* list = r.Array(r.Field(o, p, "positions", true), p + ".positions");
    for (size_t i = 0; list && i < list->size(); ++i) {
      const auto v = r.Numbers(&(*list)[i], Reader::Index(p + ".positions", i), 3);
      a.positions.emplace_back(v[0], v[1], v[2]);
    }
    if (list && list->empty()) r.Fail(p + ".positions", "expected at least one microphone");
  } else {
    r.Fail(p + ".type", "expected one of circular, positions, got \"" + type + "\"");
  }
}

void ReadRobot(Reader& r, const json::object* root, Scenario& s) {
  const json::object* o = r.Object(r.Field(root, "", "robot", true), "robot",
      {"start", "speed", "path", "loops", "self_noise_db", "array", "lasers", "odometry_noise"});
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
  robot.loops = static_cast<int>(r.Integer(o, "robot", "loops", 1));
  r.Check(robot.loops >= 1 && robot.loops <= 1000, "robot.loops", "an integer in [1, 1000]", robot.loops);
  robot.self_noise_db = r.Number(o, "robot", "self_noise_db", 0.0);
  ReadArray(r, o, s);

  const json::array* lasers = r.Array(r.Field(o, "robot", "lasers", false), "robot.lasers");
  std::set<std::string> names;
  for (size_t i = 0; lasers && i < lasers->size(); ++i) {
    const std::string p = Reader::Index("robot.lasers", i);
    const json::object* l = r.Object(&(*lasers)[i], p,
        {"name", "pose", "fov_deg", "rays", "max_range", "range_noise_std", "rate_hz", "height"});
    Laser laser;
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
    laser.rays = static_cast<int>(r.Integer(l, p, "rays", 1080));
    r.Check(laser.rays >= 1 && laser.rays <= 100000, p + ".rays", "an integer in [1, 100000]", laser.rays);
    laser.max_range = r.Number(l, p, "max_range", 30.0);
    r.Check(laser.max_range > 0, p + ".max_range", "a positive range", laser.max_range);
    laser.range_noise_std = r.Number(l, p, "range_noise_std", 0.01);
    r.Check(laser.range_noise_std >= 0, p + ".range_noise_std", "a std >= 0", laser.range_noise_std);
    laser.rate_hz = r.Number(l, p, "rate_hz", 40.0);
    r.Check(laser.rate_hz > 0 && laser.rate_hz <= 1000, p + ".rate_hz", "a rate in (0, 1000] Hz", laser.rate_hz);
    laser.height = r.Number(l, p, "height", 0.3);
    r.Check(laser.height >= 0, p + ".height", "a height >= 0", laser.height);
    robot.lasers.push_back(std::move(laser));
  }
  const json::object* n = r.Object(r.Field(o, "robot", "odometry_noise", false), "robot.odometry_noise",
                                   {"trans_per_m", "rot_per_rad", "rot_per_m"});
  robot.odometry_noise.trans_per_m = r.Number(n, "robot.odometry_noise", "trans_per_m", 0.0);
  robot.odometry_noise.rot_per_rad = r.Number(n, "robot.odometry_noise", "rot_per_rad", 0.0);
  robot.odometry_noise.rot_per_m = r.Number(n, "robot.odometry_noise", "rot_per_m", 0.0);
  for (double v : {robot.odometry_noise.trans_per_m, robot.odometry_noise.rot_per_rad,
                   robot.odometry_noise.rot_per_m})
    r.Check(v >= 0, "robot.odometry_noise", "noise figures >= 0", v);
}

void ReadProcessing(Reader& r, const json::object* root, Scenario& s) {
  const json::object* o = r.Object(r.Field(root, "", "processing", false), "processing",
      {"method", "window_s", "hop_s", "frames_per_scan", "band_hz", "azimuths", "sources"});
  Processing& p = s.processing;
  p.method = r.String(o, "processing", "method", "srp");
  if (p.method != "srp" && p.method != "srp_phat" && p.method != "music")
    r.Fail("processing.method", "expected one of srp, srp_phat, music, got \"" + p.method + "\"");
  p.window_s = r.Number(o, "processing", "window_s", 0.025);
  p.hop_s = r.Number(o, "processing", "hop_s", 0.010);
  r.Check(p.window_s > 0 && p.window_s <= 1, "processing.window_s", "a window in (0, 1] s", p.window_s);
  r.Check(p.hop_s > 0 && p.hop_s <= p.window_s, "processing.hop_s", "a hop in (0, window_s]", p.hop_s);
  p.frames_per_scan = static_cast<int>(r.Integer(o, "processing", "frames_per_scan", 10));
  r.Check(p.frames_per_scan >= 1, "processing.frames_per_scan", "an integer >= 1", p.frames_per_scan);
  if (const json::value* band = r.Field(o, "processing", "band_hz", false)) {
    const auto b = r.Numbers(band, "processing.band_hz", 2);
    p.band_min_hz = b[0];
    p.band_max_hz = b[1];
  }
  r.Check(p.band_min_hz >= 0 && p.band_min_hz < p.band_max_hz, "processing.band_hz[0]",
          "0 <= band_hz[0] < band_hz[1]", p.band_min_hz);
  r.Check(p.band_max_hz <= s.robot.array.fs / 2, "processing.band_hz[1]", "at most fs/2", p.band_max_hz);
  p.azimuths = static_cast<int>(r.Integer(o, "processing", "azimuths", 360));
  r.Check(p.azimuths >= 4 && p.azimuths <= 36000, "processing.azimuths", "an integer in [4, 36000]", p.azimuths);
  const json::value* k = r.Field(o, "processing", "sources", false);
  if (k && !k->is_null()) {
    p.music_sources = static_cast<int>(r.Integer(o, "processing", "sources"));
    r.Check(*p.music_sources >= 1 && *p.music_sources < static_cast<int>(s.robot.array.positions.size()),
            "processing.sources", "an integer in [1, mics - 1]", *p.music_sources);
  }
}

}  // namespace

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
  boost::system::error_code ec;
  json::parse_options options;
  options.allow_comments = false;
  const json::value root_value = json::parse(json_text, ec, {}, options);
  if (ec) return Status::Error("not valid JSON: " + ec.message());

  Reader r;
  const json::object* root = r.Object(&root_value, "",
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
  s.seed = static_cast<uint64_t>(r.Integer(root, "", "seed", 0));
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
    for (const auto& m : s.robot.array.positions)
      if (m.z() <= 0 || m.z() >= ceiling) return Status::Error("robot.array: microphones must be between floor and ceiling");
  }
  return s;
}

Result<Scenario> LoadScenario(const std::string& path) {
  std::ifstream file(path);
  if (!file) return Status::Error(path + ": cannot open");
  std::stringstream text;
  text << file.rdbuf();
  auto s = ParseScenario(text.str(), std::filesystem::absolute(path).string());
  if (!s.ok()) return s.status().WithContext(path);
  return s;
}

}  // namespace sonomap::sim
