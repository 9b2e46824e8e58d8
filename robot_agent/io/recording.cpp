#include "robot_agent/io/recording.h"

#include <boost/json.hpp>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/map_io.h"

namespace sonomap::io {
namespace {

namespace fs = std::filesystem;
namespace json = boost::json;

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

Result<std::vector<TimedPose>> ReadPoseCsv(const fs::path& path, bool required) {
  std::vector<TimedPose> out;
  FILE* f = std::fopen(path.c_str(), "r");
  if (!f) {
    if (!required) return out;
    return Status::Error(path.filename().string() + ": missing");
  }
  std::string line;
  const std::vector<std::string> header = {"t", "x", "y", "theta"};
  Status status;
  if (!ReadLine(f, line) || line != "t,x,y,theta")
    status = Status::Error(path.filename().string() + ": line 1: expected the header t,x,y,theta");
  std::vector<double> v;
  for (size_t line_no = 2; status.ok() && ReadLine(f, line); ++line_no) {
    const std::string where = path.filename().string() + ": line " + std::to_string(line_no);
    Status row = ParseRow(line, v, 4, &header);
    if (!row.ok()) {
      status = std::move(row).WithContext(where);
    } else if (!std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2]) || !std::isfinite(v[3])) {
      status = Status::Error(where + ": expected finite numbers");
    } else if (!out.empty() && v[0] <= out.back().t_s) {
      status = Status::Error(where + ": t = " + std::to_string(v[0]) + " is not after the previous row's " +
                             std::to_string(out.back().t_s) + " (timestamps must increase)");
    } else {
      out.push_back({v[0], {v[1], v[2], v[3]}});
    }
  }
  std::fclose(f);
  if (!status.ok()) return status;
  if (required && out.empty()) return Status::Error(path.filename().string() + ": no rows");
  return out;
}

json::array ToJson(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

}  // namespace

Result<std::unique_ptr<RecordingWriter>> RecordingWriter::Create(const std::string& dir, const RecordingMeta& meta,
                                                                 const OccupancyGrid& map) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return Status::Error(dir + ": cannot create: " + ec.message());
  std::unique_ptr<RecordingWriter> w(new RecordingWriter());
  w->dir_ = dir;
  w->channels_ = meta.microphones.size();

  json::object m;
  m["format"] = kRecordingFormat;
  m["scenario"] = meta.scenario;
  m["fs"] = meta.fs;
  m["channels"] = meta.microphones.size();
  json::array mics;
  for (const auto& p : meta.microphones) mics.push_back(ToJson(p));
  m["microphones"] = std::move(mics);
  json::array lasers;
  for (const auto& l : meta.lasers)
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
  m["start_time_unix_ns"] = ToUnixNanos(meta.start_time);
  if (meta.seed) m["seed"] = *meta.seed;
  m["speed_of_sound"] = meta.speed_of_sound;
  m["start_pose"] = json::array{meta.start_pose.x, meta.start_pose.y, RadToDeg(meta.start_pose.theta)};
  const auto& p = meta.processing;
  json::object proc{{"method", p.method}, {"window_s", p.window_s}, {"hop_s", p.hop_s},
                    {"frames_per_scan", p.frames_per_scan}, {"band_hz", json::array{p.band_min_hz, p.band_max_hz}},
                    {"azimuths", p.azimuths}};
  proc["sources"] = p.music_sources ? json::value(*p.music_sources) : json::value(nullptr);
  m["processing"] = std::move(proc);
  m["files"] = json::object{{"audio", "audio.wav"}, {"odometry", "odometry.csv"},
                            {"ground_truth", "ground_truth.csv"}, {"map", "map.yaml"}};
  {
    std::ofstream out(fs::path(dir) / "meta.json");
    out << json::serialize(m) << "\n";
    if (!out) return Status::Error(dir + "/meta.json: cannot write");
  }
  SONOMAP_RETURN_IF_ERROR(SaveMap(map, (fs::path(dir) / "map.yaml").string()));

  SF_INFO info{};
  info.samplerate = static_cast<int>(std::lround(meta.fs));
  info.channels = static_cast<int>(meta.microphones.size());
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
  if (!w->odometry_ || !w->truth_) return Status::Error(dir + ": cannot write the pose files");
  for (const auto& l : meta.lasers) {
    std::string header = "t";
    for (int i = 0; i < l.rays; ++i) header += ",r" + std::to_string(i);
    FILE* f = open_csv(LaserFile(l.name), header);
    if (!f) return Status::Error(dir + "/" + LaserFile(l.name) + ": cannot write");
    w->lasers_.push_back(f);
  }
  return w;
}

RecordingWriter::~RecordingWriter() { (void)Close(); }

Status RecordingWriter::WriteAudio(const float* interleaved, size_t frames) {
  const sf_count_t written = sf_writef_float(wav_, interleaved, static_cast<sf_count_t>(frames));
  if (written != static_cast<sf_count_t>(frames))
    return Status::Error(dir_ + "/audio.wav: write failed: " + sf_strerror(wav_));
  return OkStatus();
}

static Status WritePose(FILE* f, const TimedPose& p, const std::string& what) {
  char row[128];
  char* q = row;
  char* const end = row + sizeof row;
  for (double v : {p.t_s, p.pose.x, p.pose.y, p.pose.theta}) {
    if (q != row) *q++ = ',';
    q = WriteNumber(q, end, v);
  }
  *q++ = '\n';
  if (std::fwrite(row, 1, static_cast<size_t>(q - row), f) != static_cast<size_t>(q - row))
    return Status::Error(what + ": write failed");
  return OkStatus();
}

Status RecordingWriter::WriteOdometry(const TimedPose& p) { return WritePose(odometry_, p, dir_ + "/odometry.csv"); }
Status RecordingWriter::WriteGroundTruth(const TimedPose& p) { return WritePose(truth_, p, dir_ + "/ground_truth.csv"); }

Status RecordingWriter::WriteLaser(size_t laser, const TimedRanges& scan) {
  FILE* f = lasers_.at(laser);
  // to_chars: this is the bulk of a recording's text (2 x 1080 ranges at 40 Hz).
  std::string row(32 + scan.ranges.size() * 16, '\0');
  char* p = row.data();
  char* const end = row.data() + row.size();
  p = WriteNumber(p, end, scan.t_s);
  for (float r : scan.ranges) {
    *p++ = ',';
    p = WriteNumber(p, end, r);
  }
  *p++ = '\n';
  row.resize(static_cast<size_t>(p - row.data()));
  if (std::fwrite(row.data(), 1, row.size(), f) != row.size()) return Status::Error(dir_ + ": laser write failed");
  return OkStatus();
}

Status RecordingWriter::Close() {
  Status status;
  if (wav_) {
    if (sf_close(wav_) != 0 && status.ok()) status = Status::Error(dir_ + "/audio.wav: close failed");
    wav_ = nullptr;
  }
  for (FILE** f : {&odometry_, &truth_}) {
    if (*f && std::fclose(*f) != 0 && status.ok()) status = Status::Error(dir_ + ": close failed");
    *f = nullptr;
  }
  for (FILE*& f : lasers_) {
    if (f && std::fclose(f) != 0 && status.ok()) status = Status::Error(dir_ + ": close failed");
    f = nullptr;
  }
  return status;
}

Result<std::unique_ptr<RecordingReader>> RecordingReader::Open(const std::string& dir) {
  const fs::path root(dir);
  if (!fs::is_directory(root)) return Status::Error(dir + ": not a directory");
  std::unique_ptr<RecordingReader> r(new RecordingReader());
  const auto fail = [&](const std::string& message) { return Status::Error(dir + ": " + message); };

  // meta.json
  std::ifstream meta_file(root / "meta.json");
  if (!meta_file) return fail("meta.json: missing");
  std::stringstream text;
  text << meta_file.rdbuf();
  boost::system::error_code ec;
  const json::value meta = json::parse(text.str(), ec);
  if (ec || !meta.is_object()) return fail("meta.json: not a JSON object");
  const json::object& m = meta.as_object();
  const auto number = [&](const json::object& o, const char* key, const std::string& path) -> Result<double> {
    const auto it = o.find(key);
    if (it == o.end()) return Status::Error("meta.json: " + path + key + ": missing");
    if (!it->value().is_number())
      return Status::Error("meta.json: " + path + key + ": expected a number, got " + json::serialize(it->value()));
    return it->value().to_number<double>();
  };
  if (!m.contains("format") || m.at("format") != kRecordingFormat)
    return fail(std::string("meta.json: format: expected \"") + kRecordingFormat + "\"");
  RecordingMeta& rm = r->meta_;
  if (const auto* s = m.if_contains("scenario"); s && s->is_string()) rm.scenario = std::string(s->as_string());
  auto fs_hz = number(m, "fs", "");
  if (!fs_hz.ok()) return fail(fs_hz.message());
  rm.fs = *fs_hz;
  if (!(rm.fs > 0)) return fail("meta.json: fs: expected a positive rate");
  const auto* mics = m.if_contains("microphones");
  if (!mics || !mics->is_array() || mics->as_array().empty())
    return fail("meta.json: microphones: expected a list of [x, y, z]");
  for (size_t i = 0; i < mics->as_array().size(); ++i) {
    const json::value& p = mics->as_array()[i];
    if (!p.is_array() || p.as_array().size() != 3 || !p.as_array()[0].is_number() || !p.as_array()[1].is_number() ||
        !p.as_array()[2].is_number())
      return fail("meta.json: microphones[" + std::to_string(i) + "]: expected [x, y, z], got " + json::serialize(p));
    rm.microphones.emplace_back(p.as_array()[0].to_number<double>(), p.as_array()[1].to_number<double>(),
                                p.as_array()[2].to_number<double>());
  }
  if (auto ch = number(m, "channels", ""); ch.ok() && static_cast<size_t>(*ch) != rm.microphones.size())
    return fail("meta.json: channels: " + std::to_string(static_cast<long>(*ch)) + " channels but " +
                std::to_string(rm.microphones.size()) + " microphone positions");
  if (auto t = m.if_contains("start_time_unix_ns"); t && t->is_int64()) rm.start_time = FromUnixNanos(t->as_int64());
  if (auto s = m.if_contains("seed"); s && s->is_number()) rm.seed = s->to_number<uint64_t>();
  if (auto c = number(m, "speed_of_sound", ""); c.ok()) rm.speed_of_sound = *c;
  if (auto sp = m.if_contains("start_pose"); sp && sp->is_array() && sp->as_array().size() == 3)
    rm.start_pose = {sp->as_array()[0].to_number<double>(), sp->as_array()[1].to_number<double>(),
                     DegToRad(sp->as_array()[2].to_number<double>())};
  if (auto p = m.if_contains("processing"); p && p->is_object()) {
    const json::object& po = p->as_object();
    auto& proc = rm.processing;
    if (auto v = po.if_contains("method"); v && v->is_string()) proc.method = std::string(v->as_string());
    if (auto v = number(po, "window_s", "processing."); v.ok()) proc.window_s = *v;
    if (auto v = number(po, "hop_s", "processing."); v.ok()) proc.hop_s = *v;
    if (auto v = number(po, "frames_per_scan", "processing."); v.ok()) proc.frames_per_scan = static_cast<int>(*v);
    if (auto v = number(po, "azimuths", "processing."); v.ok()) proc.azimuths = static_cast<int>(*v);
    if (auto b = po.if_contains("band_hz"); b && b->is_array() && b->as_array().size() == 2) {
      proc.band_min_hz = b->as_array()[0].to_number<double>();
      proc.band_max_hz = b->as_array()[1].to_number<double>();
    }
    if (auto v = po.if_contains("sources"); v && v->is_number()) proc.music_sources = v->to_number<int>();
  }
  const auto* lasers = m.if_contains("lasers");
  if (lasers && !lasers->is_array()) return fail("meta.json: lasers: expected a list");
  for (size_t i = 0; lasers && i < lasers->as_array().size(); ++i) {
    const std::string path = "lasers[" + std::to_string(i) + "].";
    const json::value& lv = lasers->as_array()[i];
    if (!lv.is_object()) return fail("meta.json: " + path + ": expected an object");
    const json::object& lo = lv.as_object();
    sim::Laser l;
    if (auto n = lo.if_contains("name"); n && n->is_string()) l.name = std::string(n->as_string());
    if (l.name.empty()) return fail("meta.json: " + path + "name: missing");
    const auto* pose = lo.if_contains("pose");
    if (!pose || !pose->is_array() || pose->as_array().size() != 3)
      return fail("meta.json: " + path + "pose: expected [x, y, yaw_deg]");
    l.pose = {pose->as_array()[0].to_number<double>(), pose->as_array()[1].to_number<double>(),
              DegToRad(pose->as_array()[2].to_number<double>())};
    for (auto [key, target] : {std::pair{"height", &l.height}, {"max_range", &l.max_range},
                               {"range_noise_std", &l.range_noise_std}, {"rate_hz", &l.rate_hz}}) {
      auto v = number(lo, key, path);
      if (!v.ok()) return fail(v.message());
      *target = *v;
    }
    auto fov = number(lo, "fov_deg", path);
    auto rays = number(lo, "rays", path);
    if (!fov.ok()) return fail(fov.message());
    if (!rays.ok()) return fail(rays.message());
    l.fov = DegToRad(*fov);
    l.rays = static_cast<int>(*rays);
    if (l.rays < 1) return fail("meta.json: " + path + "rays: expected at least 1");
    rm.lasers.push_back(l);
  }

  // audio.wav
  const std::string wav_path = (root / "audio.wav").string();
  if (!fs::exists(wav_path)) return fail("audio.wav: missing");
  SF_INFO info{};
  r->wav_ = sf_open(wav_path.c_str(), SFM_READ, &info);
  if (!r->wav_) return fail(std::string("audio.wav: cannot read: ") + sf_strerror(nullptr));
  if (static_cast<size_t>(info.channels) != rm.microphones.size())
    return fail("audio.wav: " + std::to_string(info.channels) + " channels, but meta.json has " +
                std::to_string(rm.microphones.size()) + " microphones");
  if (std::abs(info.samplerate - rm.fs) > 1e-6)
    return fail("audio.wav: sampled at " + std::to_string(info.samplerate) + " Hz, meta.json says fs = " +
                std::to_string(rm.fs));
  r->audio_frames_ = info.frames;

  // Poses.
  auto odom = ReadPoseCsv(root / "odometry.csv", true);
  if (!odom.ok()) return fail(odom.message());
  r->odometry_ = std::move(odom).value();
  auto truth = ReadPoseCsv(root / "ground_truth.csv", false);
  if (!truth.ok()) return fail(truth.message());
  r->ground_truth_ = std::move(truth).value();

  // Lasers: checked in one streaming pass, then reopened for reading.
  std::vector<double> values;
  for (const auto& l : rm.lasers) {
    const std::string name = LaserFile(l.name);
    FILE* f = std::fopen((root / name).c_str(), "r");
    if (!f) return fail(name + ": missing");
    std::string line;
    size_t count = 0;
    double last_t = -std::numeric_limits<double>::infinity();
    Status status;
    if (!ReadLine(f, line) || line.rfind("t,r0", 0) != 0)
      status = Status::Error(name + ": line 1: expected the header t,r0,r1,...");
    for (size_t line_no = 2; status.ok() && ReadLine(f, line); ++line_no) {
      const std::string where = name + ": line " + std::to_string(line_no);
      Status row = ParseRow(line, values, static_cast<size_t>(l.rays) + 1, nullptr);
      if (!row.ok()) {
        status = std::move(row).WithContext(where);
      } else if (!(values[0] > last_t)) {
        status = Status::Error(where + ": t = " + std::to_string(values[0]) +
                               " is not after the previous row's (timestamps must increase)");
      } else {
        last_t = values[0];
        ++count;
      }
    }
    std::fclose(f);
    if (!status.ok()) return fail(status.message());
    r->laser_counts_.push_back(count);
    FILE* reopened = std::fopen((root / name).c_str(), "r");
    if (!reopened) return fail(name + ": cannot reopen");
    ReadLine(reopened, line);  // header
    r->laser_files_.push_back(reopened);
  }

  // The prior map.
  auto map = LoadMap((root / "map.yaml").string());
  if (!map.ok()) return fail(map.message());
  r->map_ = std::move(map).value();
  return r;
}

RecordingReader::~RecordingReader() {
  if (wav_) sf_close(wav_);
  for (FILE* f : laser_files_) std::fclose(f);
}

size_t RecordingReader::ReadAudio(float* out, size_t frames) {
  return static_cast<size_t>(sf_readf_float(wav_, out, static_cast<sf_count_t>(frames)));
}

bool RecordingReader::ReadLaser(size_t laser, TimedRanges& out) {
  if (!ReadLine(laser_files_.at(laser), line_)) return false;
  // Rows were validated on Open; a file changed since reads as ended.
  const auto comma = line_.find(',');
  if (comma == std::string::npos) return false;
  if (std::from_chars(line_.data(), line_.data() + comma, out.t_s).ec != std::errc()) return false;
  std::vector<float> ranges;
  if (!ParseRow(line_.substr(comma + 1), ranges, static_cast<size_t>(meta_.lasers[laser].rays), nullptr).ok()) return false;
  out.ranges = std::move(ranges);
  return true;
}

}  // namespace sonomap::io
