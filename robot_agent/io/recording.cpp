// The recording format's writer and reader in one file (about 600 lines):
// they must agree on every file of the format (robot_agent/README.md,
// "Recording format"), and the reader's checks name what the writer wrote.
#include "robot_agent/io/recording.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>

#include "common/json_reader.h"
#include "common/json_text.h"
#include "common/map_io.h"

namespace sonomap::io {
namespace {

namespace fs = std::filesystem;
namespace json = boost::json;

// Why a file did not open: "missing" only when it is not there.
std::string OpenProblem(const fs::path& path, int error) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return "missing";
  if (fs::is_directory(path, ec)) return "is a folder; expected a file";
  return std::string("cannot read: ") + std::strerror(error);
}

std::string LaserFile(const std::string& name) { return "laser_" + name + ".csv"; }

// Reads one line (any length) into `line`; false at end of file.
bool ReadLine(FILE* f, std::string& line) {
  line.clear();
  char buf[65536];
  while (std::fgets(buf, sizeof buf, f)) {
    line += buf;
    if (!line.empty() && line.back() == '\n') {
      line.pop_back();
      if (!line.empty() && line.back() == '\r') line.pop_back();
      return true;
    }
  }
  return !line.empty();
}

// Splits a CSV row of numbers ("inf" is +inf); the error names the column.
// from_chars: exact, so values written shortest-round-trip read back the same.
template <typename T>
Status ParseRow(const std::string& line, std::vector<T>& values, size_t expected,
                const std::vector<std::string>* header) {
  values.clear();
  const char* p = line.data();
  const char* const end = line.data() + line.size();
  while (true) {
    T v{};
    const auto [next, ec] = std::from_chars(p, end, v);
    const size_t column = values.size();
    if (ec != std::errc() || std::isnan(v)) {
      const std::string name = header && column < header->size() ? (*header)[column] : std::to_string(column);
      const char* stop = std::find(p, end, ',');
      return Status::Error("column " + name + ": expected a number, got \"" + std::string(p, stop) + "\"");
    }
    values.push_back(v);
    p = next;
    if (p == end) break;
    if (*p != ',') return Status::Error("expected ',' after column " + std::to_string(column));
    ++p;
  }
  if (values.size() != expected)
    return Status::Error("expected " + std::to_string(expected) + " columns, got " + std::to_string(values.size()));
  return OkStatus();
}

// Appends the shortest text that reads back as exactly `v`.
template <typename T>
char* WriteNumber(char* p, char* end, T v) {
  if (std::isinf(v)) {
    std::memcpy(p, "inf", 3);
    return p + 3;
  }
  return std::to_chars(p, end, v).ptr;
}

// The fastest a robot mapping a building moves, m/s (the scenarios allow 5).
constexpr double kMaxRobotSpeed = 10.0;

Result<std::vector<sensor::TimedPose>> ReadPoseCsv(const fs::path& path, bool required, Time start) {
  std::vector<sensor::TimedPose> out;
  FILE* f = std::fopen(path.c_str(), "r");
  if (!f) {
    const int error = errno;
    std::error_code ec;
    if (!required && !fs::exists(path, ec)) return out;
    return Status::Error(path.filename().string() + ": " + OpenProblem(path, error));
  }
  std::string line;
  const std::vector<std::string> header = {"t", "x", "y", "theta"};
  Status status;
  if (!ReadLine(f, line) || line != "t,x,y,theta")
    status = Status::Error(path.filename().string() + ": line 1: expected the header t,x,y,theta");
  std::vector<double> v;
  double last_t = -std::numeric_limits<double>::infinity();
  for (size_t line_no = 2; status.ok() && ReadLine(f, line); ++line_no) {
    const std::string where = path.filename().string() + ": line " + std::to_string(line_no);
    Status row = ParseRow(line, v, 4, &header);
    if (!row.ok()) {
      status = std::move(row).WithContext(where);
    } else if (!std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2]) || !std::isfinite(v[3])) {
      status = Status::Error(where + ": expected finite numbers");
    } else if (!(v[0] > last_t)) {
      status = Status::Error(where + ": t = " + std::to_string(v[0]) + " is not after the previous row's " +
                             std::to_string(last_t) + " (timestamps must increase)");
    } else if (std::abs(v[0]) > 1e7) {
      status = Status::Error(where + ": t = " + std::to_string(v[0]) + " s is out of range (at most 1e7 s from the start)");
    } else if (const double moved = out.empty() ? 0.0 : std::hypot(v[1] - out.back().pose.x, v[2] - out.back().pose.y);
               moved > kMaxRobotSpeed * (v[0] - last_t) + 0.5) {
      // Faster than any robot indoors (with half a metre for a
      // localisation's correction): a unit error or a reset, not motion.
      status = Status::Error(where + ": the pose moves " + NumberText(moved) + " m in " + NumberText(v[0] - last_t) +
                             " s (at most " + NumberText(kMaxRobotSpeed) + " m/s)");
    } else {
      last_t = v[0];
      out.push_back({start + FromSeconds(v[0]), {v[1], v[2], v[3]}});
    }
  }
  std::fclose(f);
  if (!status.ok()) return status;
  if (required && out.empty()) return Status::Error(path.filename().string() + ": no rows");
  return out;
}

// The frames a WAV (RIFF or RF64) header declares, read from the chunk
// headers themselves: libsndfile quietly shortens a file cut mid-data to what
// is there, and a cut recording must not pass as whole. nullopt when the
// header cannot be read this way (then libsndfile's count stands).
std::optional<int64_t> DeclaredWavBytes(const std::string& path, int64_t& data_offset) {
  std::ifstream in(path, std::ios::binary);
  char id[4];
  uint32_t size32 = 0;
  in.read(id, 4);
  if (!in || (std::memcmp(id, "RIFF", 4) != 0 && std::memcmp(id, "RF64", 4) != 0)) return std::nullopt;
  in.seekg(12);
  std::optional<uint64_t> ds64_data;
  for (int chunks = 0; chunks < 64 && in; ++chunks) {
    in.read(id, 4);
    in.read(reinterpret_cast<char*>(&size32), 4);  // little-endian on every machine we build for
    if (!in) return std::nullopt;
    const int64_t body = static_cast<int64_t>(in.tellg());
    if (std::memcmp(id, "ds64", 4) == 0) {
      uint64_t riff_size = 0, data_size = 0;
      in.read(reinterpret_cast<char*>(&riff_size), 8);
      in.read(reinterpret_cast<char*>(&data_size), 8);
      ds64_data = data_size;
    } else if (std::memcmp(id, "data", 4) == 0) {
      data_offset = body;
      if (size32 == 0xFFFFFFFFu && ds64_data) return static_cast<int64_t>(*ds64_data);
      return static_cast<int64_t>(size32);
    }
    in.seekg(body + static_cast<int64_t>(size32) + (size32 & 1));
  }
  return std::nullopt;
}

json::array ToJson(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

// meta.json: the setup of the recording, read with the field-path reader
// (every error names the field and the value).
Status ReadMeta(const std::string& text, seams::SensorSetup& setup) {
  auto parsed = ParseJson(text);
  if (!parsed.ok()) return parsed.status();
  JsonReader r;
  const auto* m = r.ObjectAt(&*parsed, "", {"format", "scenario", "description", "fs", "channels", "microphones", "lasers",
                                            "start_time_unix_ns", "seed", "speed_of_sound", "start_pose", "processing", "files",
                                            "truth_sources"});
  if (r.error()) return r.status();
  const std::string format = r.String(m, "", "format");
  if (!r.error() && format != kRecordingFormat)
    r.Fail("format", std::string("expected \"") + kRecordingFormat + "\", got \"" + format + "\"");
  setup.name = r.String(m, "", "scenario", "");
  setup.description = r.String(m, "", "description", "replay " + setup.name);
  setup.array.sample_rate_hz = r.Number(m, "", "fs");
  r.Check(setup.array.sample_rate_hz >= 1000 && setup.array.sample_rate_hz <= 384000, "fs",
          "a sampling rate in [1000, 384000] Hz", setup.array.sample_rate_hz);
  if (const auto* mics = r.Field(m, "", "microphones", true)) sensor::ReadMicrophones(r, mics, "microphones", setup.array);
  const long long channels = r.Integer(m, "", "channels", static_cast<long long>(setup.array.channels()), 1, sensor::kMaxMicrophones);
  if (!r.error() && static_cast<size_t>(channels) != setup.array.channels())
    r.Fail("channels", std::to_string(channels) + " channels but " + std::to_string(setup.array.channels()) +
                           " microphone positions");
  if (!r.error()) {
    r.Fail(setup.array.Validate());
  }
  setup.start_time = FromUnixNanos(r.Integer(m, "", "start_time_unix_ns", 0, std::numeric_limits<int64_t>::min() / 2,
                                             std::numeric_limits<int64_t>::max() / 2));
  if (r.Field(m, "", "seed", false))
    setup.seed = static_cast<uint64_t>(r.Integer(m, "", "seed", 0, 0, std::numeric_limits<int64_t>::max()));
  // Required: localisation starts from it, and a guess of (0, 0, 0) puts a
  // replay metres off without a word.
  if (const auto* sp = r.Field(m, "", "start_pose", true)) {
    const auto pose = r.Numbers(sp, "start_pose", 3);
    setup.start_pose = {pose[0], pose[1], DegToRad(pose[2])};
  }
  if (const auto* lasers = r.ArrayAt(r.Field(m, "", "lasers", false), "lasers")) {
    for (size_t i = 0; i < lasers->size() && !r.error(); ++i) {
      const std::string path = JsonReader::Index("lasers", i);
      const auto* o = r.ObjectAt(&(*lasers)[i], path, {"name", "pose", "height", "fov_deg", "rays", "max_range",
                                                       "range_noise_std", "rate_hz", "file"});
      sensor::LaserMounting l;
      l.name = r.String(o, path, "name");
      const auto p = r.Numbers(r.Field(o, path, "pose", true), path + ".pose", 3);
      l.pose = {p[0], p[1], DegToRad(p[2])};
      l.height = r.Number(o, path, "height");
      l.fov = DegToRad(r.Number(o, path, "fov_deg"));
      l.rays = static_cast<int>(r.Integer(o, path, "rays", std::nullopt, 1, sensor::kMaxLaserRays));
      l.max_range = r.Number(o, path, "max_range");
      l.range_noise_std = r.Number(o, path, "range_noise_std", 0.0);
      l.rate_hz = r.Number(o, path, "rate_hz");
      const std::string file = r.String(o, path, "file", LaserFile(l.name));
      if (!r.error() && file != LaserFile(l.name))
        r.Fail(path + ".file", "expected \"" + LaserFile(l.name) + "\" (laser_NAME.csv), got \"" + file + "\"");
      if (!r.error()) {
        r.Fail(l.Validate(path + "."));
      }
      for (const auto& other : setup.lasers)
        if (other.name == l.name) r.Fail(path + ".name", "duplicate \"" + l.name + "\"");
      setup.lasers.push_back(l);
    }
  }
  if (const auto* truth = r.ArrayAt(r.Field(m, "", "truth_sources", false), "truth_sources")) {
    for (size_t i = 0; i < truth->size() && !r.error(); ++i) {
      const std::string path = JsonReader::Index("truth_sources", i);
      const auto* o = r.ObjectAt(&(*truth)[i], path, {"id", "position"});
      seams::TruthSource t;
      t.id = r.String(o, path, "id");
      t.position = r.Point(r.Field(o, path, "position", true), path + ".position");
      setup.truth_sources.push_back(t);
    }
  }
  // Recordings before processing.speed_of_sound kept it at the top level.
  sensor::ProcessingOptions defaults;
  defaults.speed_of_sound = r.Number(m, "", "speed_of_sound", defaults.speed_of_sound);
  r.Check(defaults.speed_of_sound >= 100 && defaults.speed_of_sound <= 2000, "speed_of_sound", "a speed in [100, 2000] m/s",
          defaults.speed_of_sound);
  if (!r.error())
    setup.processing = sensor::ReadProcessingOptions(r, r.Field(m, "", "processing", false), "processing", setup.array, defaults);
  // Older recordings list the fixed file names; they must be the fixed ones.
  if (const auto* files = r.ObjectAt(r.Field(m, "", "files", false), "files", {"audio", "odometry", "ground_truth", "map"}))
    for (const auto& [key, name] : {std::pair{"audio", "audio.wav"}, {"odometry", "odometry.csv"},
                                    {"ground_truth", "ground_truth.csv"}, {"map", "map.yaml"}})
      if (r.String(files, "files", key, name) != name)
        r.Fail(std::string("files.") + key, std::string("expected \"") + name + "\" (the names are fixed)");
  return r.status();
}

}  // namespace

Result<std::unique_ptr<RecordingWriter>> RecordingWriter::Create(const std::string& target,
                                                                 const seams::SensorSetup& setup,
                                                                 bool replace_existing) {
  SONOMAP_RETURN_IF_ERROR(CheckOutputPath("--out", target, {}, replace_existing));
  std::unique_ptr<RecordingWriter> w(new RecordingWriter(target));
  const std::string& dir = w->output_.path();
  std::error_code ec;
  if (const fs::path parent = fs::path(target).parent_path(); !parent.empty()) fs::create_directories(parent, ec);
  fs::create_directory(dir, ec);
  if (ec) return Status::Error(target + ": cannot create: " + ec.message());
  w->start_time_ = setup.start_time;
  w->map_ = setup.map;
  w->truth_sources_ = setup.truth_sources;
  w->channels_ = setup.array.channels();

  json::object m;
  m["format"] = kRecordingFormat;
  m["scenario"] = setup.name;
  m["description"] = setup.description;
  m["fs"] = setup.array.sample_rate_hz;
  m["channels"] = setup.array.channels();
  json::array mics;
  for (const auto& p : setup.array.microphones) mics.push_back(ToJson(p));
  m["microphones"] = std::move(mics);
  json::array lasers;
  for (const auto& l : setup.lasers)
    lasers.push_back(json::object{{"name", l.name},
                                  {"pose", json::array{l.pose.x, l.pose.y, RadToDeg(l.pose.theta)}},
                                  {"height", l.height},
                                  {"fov_deg", RadToDeg(l.fov)},
                                  {"rays", l.rays},
                                  {"max_range", l.max_range},
                                  {"range_noise_std", l.range_noise_std},
                                  {"rate_hz", l.rate_hz},
                                  {"file", LaserFile(l.name)}});
  m["lasers"] = std::move(lasers);
  m["start_time_unix_ns"] = ToUnixNanos(setup.start_time);
  if (setup.seed) m["seed"] = *setup.seed;
  m["start_pose"] = json::array{setup.start_pose.x, setup.start_pose.y, RadToDeg(setup.start_pose.theta)};
  const auto& p = setup.processing;
  json::array methods;
  for (auto method : p.methods) methods.push_back(json::string(sensor::MethodName(method)));
  json::object proc{{"methods", std::move(methods)}, {"window_s", p.window_s}, {"hop_s", p.hop_s},
                    {"frames_per_scan", p.frames_per_scan}, {"band_hz", json::array{p.band_min_hz, p.band_max_hz}},
                    {"azimuths", p.azimuths}, {"speed_of_sound", p.speed_of_sound}};
  proc["sources"] = p.music_sources > 0 ? json::value(p.music_sources) : json::value(nullptr);
  m["processing"] = std::move(proc);
  if (!setup.truth_sources.empty()) {
    json::array truth;
    for (const auto& t : setup.truth_sources)
      truth.push_back(json::object{{"id", t.id}, {"position", json::array{t.position.x(), t.position.y()}}});
    m["truth_sources"] = std::move(truth);
  }
  {
    std::ofstream out(fs::path(dir) / "meta.json");
    out << JsonText(m) << "\n";
    if (!out) return Status::Error(target + "/meta.json: cannot write");
  }
  SONOMAP_RETURN_IF_ERROR(SaveMap(setup.map, (fs::path(dir) / "map.yaml").string()));

  SF_INFO info{};
  info.samplerate = static_cast<int>(std::lround(setup.array.sample_rate_hz));
  info.channels = static_cast<int>(setup.array.channels());
  info.format = SF_FORMAT_WAV | SF_FORMAT_FLOAT;
  // Long multichannel runs pass 4 GiB quickly; RF64 takes over then.
  const std::string wav_path = (fs::path(dir) / "audio.wav").string();
  w->wav_ = sf_open(wav_path.c_str(), SFM_WRITE, &info);
  if (!w->wav_) return Status::Error(wav_path + ": cannot write: " + sf_strerror(nullptr));
  sf_command(w->wav_, SFC_RF64_AUTO_DOWNGRADE, nullptr, SF_TRUE);

  const auto open_csv = [&](const std::string& name, const std::string& header) -> FILE* {
    FILE* f = std::fopen((fs::path(dir) / name).c_str(), "w");
    if (f) std::fprintf(f, "%s\n", header.c_str());
    return f;
  };
  w->odometry_ = open_csv("odometry.csv", "t,x,y,theta");
  w->truth_ = open_csv("ground_truth.csv", "t,x,y,theta");
  if (!w->odometry_ || !w->truth_) return Status::Error(target + ": cannot write the pose files");
  for (const auto& l : setup.lasers) {
    std::string header = "t";
    for (int i = 0; i < l.rays; ++i) header += ",r" + std::to_string(i);
    FILE* f = open_csv(LaserFile(l.name), header);
    if (!f) return Status::Error(target + "/" + LaserFile(l.name) + ": cannot write");
    w->lasers_.push_back(f);
  }
  return w;
}

RecordingWriter::~RecordingWriter() { (void)CloseFiles(); }

Status RecordingWriter::WriteAudio(const float* interleaved, size_t frames) {
  const sf_count_t written = sf_writef_float(wav_, interleaved, static_cast<sf_count_t>(frames));
  if (written != static_cast<sf_count_t>(frames))
    return Status::Error(output_.target() + "/audio.wav: write failed: " + sf_strerror(wav_));
  return OkStatus();
}

static Status WritePose(FILE* f, double t_s, const Pose2& pose, const std::string& what) {
  char row[128];
  char* q = row;
  char* const end = row + sizeof row;
  for (double v : {t_s, pose.x, pose.y, pose.theta}) {
    if (q != row) *q++ = ',';
    q = WriteNumber(q, end, v);
  }
  *q++ = '\n';
  if (std::fwrite(row, 1, static_cast<size_t>(q - row), f) != static_cast<size_t>(q - row))
    return Status::Error(what + ": write failed");
  return OkStatus();
}

// One point per map cell travelled: the line is as fine as the map.
void RecordingWriter::AddToTrajectory(const Eigen::Vector2d& p) {
  if (trajectory_.empty() || (p - trajectory_.back()).norm() >= map_.resolution()) trajectory_.push_back(p);
}

// Seconds since the recording's start: FromSeconds reads them back as the same nanoseconds.
Status RecordingWriter::WriteOdometry(const sensor::TimedPose& p) {
  if (!trajectory_from_truth_) AddToTrajectory(p.pose.translation());
  return WritePose(odometry_, ToSeconds(p.time - start_time_), p.pose, output_.target() + "/odometry.csv");
}
Status RecordingWriter::WriteGroundTruth(const sensor::TimedPose& p) {
  if (!trajectory_from_truth_) trajectory_.clear();  // the truth, when there is one, is the better line
  trajectory_from_truth_ = true;
  AddToTrajectory(p.pose.translation());
  return WritePose(truth_, ToSeconds(p.time - start_time_), p.pose, output_.target() + "/ground_truth.csv");
}

Status RecordingWriter::WriteLaser(size_t laser, Time time, const std::vector<float>& ranges) {
  FILE* f = lasers_.at(laser);
  // to_chars: this is the bulk of a recording's text (2 x 1080 ranges at 40 Hz).
  std::string row(32 + ranges.size() * 16, '\0');
  char* p = row.data();
  char* const end = row.data() + row.size();
  p = WriteNumber(p, end, ToSeconds(time - start_time_));
  for (float r : ranges) {
    *p++ = ',';
    p = WriteNumber(p, end, r);
  }
  *p++ = '\n';
  row.resize(static_cast<size_t>(p - row.data()));
  if (std::fwrite(row.data(), 1, row.size(), f) != row.size()) return Status::Error(output_.target() + ": laser write failed");
  return OkStatus();
}

Status RecordingWriter::Write(const seams::SensorChunk& chunk) {
  SONOMAP_RETURN_IF_ERROR(WriteAudio(chunk.audio.data(), chunk.samples));
  for (const auto& p : chunk.ground_truth) SONOMAP_RETURN_IF_ERROR(WriteGroundTruth(p));
  for (const auto& p : chunk.odometry) SONOMAP_RETURN_IF_ERROR(WriteOdometry(p));
  for (const auto& s : chunk.sweeps) SONOMAP_RETURN_IF_ERROR(WriteLaser(static_cast<size_t>(s.laser), s.time, s.ranges));
  return OkStatus();
}

Status RecordingWriter::Close() {
  SONOMAP_RETURN_IF_ERROR(CloseFiles());
  std::vector<MapMarker> sources;
  for (const auto& t : truth_sources_) sources.push_back({t.id, t.position});
  SONOMAP_RETURN_IF_ERROR(SaveMapPng(map_, (fs::path(output_.path()) / "map.png").string(), trajectory_, sources));
  return output_.Commit();
}

Status RecordingWriter::CloseFiles() {
  Status status;
  if (wav_) {
    if (sf_close(wav_) != 0 && status.ok()) status = Status::Error(output_.target() + "/audio.wav: close failed");
    wav_ = nullptr;
  }
  for (FILE** f : {&odometry_, &truth_}) {
    if (*f && std::fclose(*f) != 0 && status.ok()) status = Status::Error(output_.target() + ": close failed");
    *f = nullptr;
  }
  for (FILE*& f : lasers_) {
    if (f && std::fclose(f) != 0 && status.ok()) status = Status::Error(output_.target() + ": close failed");
    f = nullptr;
  }
  return status;
}

Result<std::unique_ptr<RecordingReader>> RecordingReader::Open(const std::string& dir) {
  const fs::path root(dir);
  std::error_code ec;  // every file-system query with an error code: a bad name is an error, not an exception
  if (!fs::is_directory(root, ec))
    return Status::Error(dir + ": not a directory" +
                         (ec && ec != std::errc::no_such_file_or_directory ? " (" + ec.message() + ")" : ""));
  std::unique_ptr<RecordingReader> r(new RecordingReader());
  const auto fail = [&](const std::string& message) { return Status::Error(dir + ": " + message); };

  // meta.json
  std::ifstream meta_file(root / "meta.json");
  if (!meta_file) return fail("meta.json: " + OpenProblem(root / "meta.json", errno));
  std::stringstream text;
  text << meta_file.rdbuf();
  if (const Status s = ReadMeta(text.str(), r->setup_); !s.ok()) return fail("meta.json: " + s.message());
  seams::SensorSetup& rm = r->setup_;

  // audio.wav
  const std::string wav_path = (root / "audio.wav").string();
  if (!fs::exists(wav_path, ec)) return fail("audio.wav: missing");
  if (fs::is_directory(wav_path, ec)) return fail("audio.wav: is a folder; expected a WAV file");
  SF_INFO info{};
  r->wav_ = sf_open(wav_path.c_str(), SFM_READ, &info);
  if (!r->wav_) return fail(std::string("audio.wav: cannot read: ") + sf_strerror(nullptr));
  if (static_cast<size_t>(info.channels) != rm.array.channels())
    return fail("audio.wav: " + std::to_string(info.channels) + " channels, but meta.json has " +
                std::to_string(rm.array.channels()) + " microphones");
  if (std::abs(info.samplerate - rm.array.sample_rate_hz) > 1e-6)
    return fail("audio.wav: sampled at " + std::to_string(info.samplerate) + " Hz, meta.json says fs = " +
                std::to_string(rm.array.sample_rate_hz));
  r->audio_frames_ = info.frames;
  if (info.frames <= 0) return fail("audio.wav: no samples");
  int64_t data_offset = 0;
  std::error_code size_ec;
  const auto file_bytes = static_cast<int64_t>(fs::file_size(wav_path, size_ec));
  if (const auto declared = DeclaredWavBytes(wav_path, data_offset); declared && !size_ec) {
    const int64_t frame_bytes = static_cast<int64_t>(sizeof(float)) * info.channels;
    if (info.format == (SF_FORMAT_WAV | SF_FORMAT_FLOAT) || info.format == (SF_FORMAT_RF64 | SF_FORMAT_FLOAT)) {
      if (data_offset + *declared > file_bytes)
        return fail("audio.wav: cut short: the header declares " + std::to_string(*declared / frame_bytes) +
                    " frames, the file holds " + std::to_string((file_bytes - data_offset) / frame_bytes));
    }
  }
  rm.expected_duration_s = r->duration_s();

  // Poses.
  auto odom = ReadPoseCsv(root / "odometry.csv", true, rm.start_time);
  if (!odom.ok()) return fail(odom.message());
  r->odometry_ = std::move(odom).value();
  // The localisation needs odometry for the whole audio: a gap at the end
  // longer than half a second means a cut or mismatched file.
  if (const double last = ToSeconds(r->odometry_.back().time - rm.start_time); last < r->duration_s() - 0.5) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "odometry.csv: ends at t = %.3f s, but the audio lasts %.3f s", last, r->duration_s());
    return fail(buf);
  }
  auto truth = ReadPoseCsv(root / "ground_truth.csv", false, rm.start_time);
  if (!truth.ok()) return fail(truth.message());
  r->ground_truth_ = std::move(truth).value();

  // Lasers: checked in one streaming pass, then reopened for reading.
  std::vector<double> values;
  for (const auto& l : rm.lasers) {
    const std::string name = LaserFile(l.name);  // meta.json's lasers[].file
    FILE* f = std::fopen((root / name).c_str(), "r");
    if (!f) return fail(name + ": " + OpenProblem(root / name, errno));
    std::string line;
    size_t count = 0;
    double last_t = -std::numeric_limits<double>::infinity();
    Status status;
    if (!ReadLine(f, line) || line.rfind("t,r0", 0) != 0)
      status = Status::Error(name + ": line 1: expected the header t,r0,r1,...");
    else if (const auto names = static_cast<size_t>(std::count(line.begin(), line.end(), ',')) + 1;
             names != static_cast<size_t>(l.rays) + 1)
      status = Status::Error(name + ": line 1: the header has " + std::to_string(names) + " names; expected t and " +
                             std::to_string(l.rays) + " ranges (meta.json's rays)");
    for (size_t line_no = 2; status.ok() && ReadLine(f, line); ++line_no) {
      const std::string where = name + ": line " + std::to_string(line_no);
      Status row = ParseRow(line, values, static_cast<size_t>(l.rays) + 1, nullptr);
      if (!row.ok()) {
        status = std::move(row).WithContext(where);
      } else if (!(values[0] > last_t)) {
        status = Status::Error(where + ": t = " + std::to_string(values[0]) +
                               " is not after the previous row's (timestamps must increase)");
      } else if (values[0] > r->duration_s() + 1.0) {
        // Seconds since the start, as audio.wav's: a sweep past its end is of another clock (ms?).
        status = Status::Error(where + ": t = " + NumberText(values[0]) + " s is past the audio's end (" +
                               NumberText(r->duration_s()) + " s); times are seconds since the recording's start");
      } else if (const auto bad = std::find_if(values.begin() + 1, values.end(),
                                               [&](double v) { return !(v >= 0 && (v <= l.max_range || std::isinf(v))); });
                 bad != values.end()) {
        status = Status::Error(where + ": r" + std::to_string(bad - values.begin() - 1) + " = " + NumberText(*bad) +
                               ": expected a range in [0, " + NumberText(l.max_range) + "] m or inf (no return)");
      } else {
        last_t = values[0];
        ++count;
      }
    }
    std::fclose(f);
    if (status.ok() && count == 0) status = Status::Error(name + ": no sweeps (a header only); a laser meta.json declares has sweeps");
    if (!status.ok()) return fail(status.message());
    r->laser_counts_.push_back(count);
    FILE* reopened = std::fopen((root / name).c_str(), "r");
    if (!reopened) return fail(name + ": cannot reopen");
    ReadLine(reopened, line);  // header
    r->laser_files_.push_back(reopened);
    r->laser_rows_read_.push_back(0);
  }

  // The prior map.
  auto map = LoadMap((root / "map.yaml").string());
  if (!map.ok()) return fail(map.message());
  rm.map = std::move(map).value();
  return r;
}

RecordingReader::~RecordingReader() {
  if (wav_) sf_close(wav_);
  for (FILE* f : laser_files_) std::fclose(f);
}

Result<size_t> RecordingReader::ReadAudio(float* out, size_t frames) {
  const auto got = static_cast<size_t>(sf_readf_float(wav_, out, static_cast<sf_count_t>(frames)));
  audio_read_ += static_cast<int64_t>(got);
  if (got < frames && audio_read_ < audio_frames_) {
    // libsndfile says "No Error." for a file that simply ends early.
    const std::string why = sf_error(wav_) != SF_ERR_NO_ERROR ? std::string(" (") + sf_strerror(wav_) + ")" : "";
    return Status::Error("audio.wav: ends at frame " + std::to_string(audio_read_) + " of the " + std::to_string(audio_frames_) +
                         " its header declared" + why + ": changed or cut short since it was checked");
  }
  return got;
}

Result<bool> RecordingReader::ReadLaser(size_t laser, Time& time, std::vector<float>& ranges) {
  // Rows were validated on Open: one that no longer parses, or a file that
  // ends before the sweeps counted then, was changed since.
  const auto file = [&] { return LaserFile(setup_.lasers[laser].name); };
  size_t& row = laser_rows_read_.at(laser);
  if (!ReadLine(laser_files_.at(laser), line_)) {
    if (row < laser_counts_[laser])
      return Status::Error(file() + ": ends after " + std::to_string(row) + " of its " + std::to_string(laser_counts_[laser]) +
                           " sweeps: changed or cut short since it was checked");
    return false;
  }
  ++row;
  const auto changed = [&] {
    return Status::Error(file() + ": line " + std::to_string(row + 1) + ": no longer a row of t and " +
                         std::to_string(setup_.lasers[laser].rays) + " ranges: changed since it was checked");
  };
  const auto comma = line_.find(',');
  if (comma == std::string::npos) return changed();
  double t_s = 0;
  if (std::from_chars(line_.data(), line_.data() + comma, t_s).ec != std::errc()) return changed();
  if (!ParseRow(line_.substr(comma + 1), ranges, static_cast<size_t>(setup_.lasers[laser].rays), nullptr).ok()) return changed();
  time = setup_.start_time + FromSeconds(t_s);
  return true;
}

}  // namespace sonomap::io
