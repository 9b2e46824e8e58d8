#include "robot_agent/bag/bag_import.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <set>

#include "common/time.h"
#include "robot_agent/bag/bag_file.h"
#include "robot_agent/bag/ros_message.h"
#include "robot_agent/io/recording.h"
#include "robot_agent/seams/sensor_source.h"

namespace sonomap::bag {

namespace {

constexpr const char* kLaserScan = "sensor_msgs/LaserScan";
constexpr const char* kOdometry = "nav_msgs/Odometry";
constexpr const char* kOccupancyGrid = "nav_msgs/OccupancyGrid";
constexpr const char* kAudioData = "audio_common_msgs/AudioData";
constexpr const char* kAudioStamped = "audio_common_msgs/AudioDataStamped";
constexpr const char* kAudioInfo = "audio_common_msgs/AudioInfo";
bool IsTf(const std::string& type) { return type == "tf2_msgs/TFMessage" || type == "tf/tfMessage"; }

// tf1 wrote frame ids with a leading slash; tf2 without.
std::string Frame(std::string id) {
  while (!id.empty() && id.front() == '/') id.erase(0, 1);
  return id;
}

double Yaw(const Eigen::Quaterniond& q) {
  return std::atan2(2 * (q.w() * q.z() + q.x() * q.y()), 1 - 2 * (q.y() * q.y() + q.z() * q.z()));
}

// Every field the importer reads is looked up by name: a message whose
// definition lacks one is "another type than expected", named.
class Fields {
 public:
  Fields(const RosValue& v, std::string where) : v_(v), where_(std::move(where)) {}
  bool ok() const { return error_.empty(); }
  const std::string& error() const { return error_; }
  double Number(std::string_view path) {
    const RosValue* f = Get(path, RosValue::Kind::kNumber);
    return f ? f->number : 0.0;
  }
  int64_t Stamp(std::string_view path) {
    const RosValue* f = Get(path, RosValue::Kind::kTime);
    return f ? f->Nanoseconds() : 0;
  }
  std::string Text(std::string_view path) {
    const RosValue* f = Get(path, RosValue::Kind::kString);
    return f ? f->text : std::string();
  }
  const RosValue* Array(std::string_view path) { return Get(path, RosValue::Kind::kPrimitiveArray); }
  const RosValue* Items(std::string_view path) { return Get(path, RosValue::Kind::kArray); }
  Eigen::Quaterniond Quaternion(const std::string& path) {
    return Eigen::Quaterniond(Number(path + ".w"), Number(path + ".x"), Number(path + ".y"), Number(path + ".z"));
  }
  Eigen::Vector3d Vector(const std::string& path) {
    return {Number(path + ".x"), Number(path + ".y"), Number(path + ".z")};
  }

 private:
  const RosValue* Get(std::string_view path, RosValue::Kind kind) {
    const RosValue* f = v_.Find(path);
    if ((!f || f->kind != kind) && error_.empty()) error_ = where_ + ": has no field " + std::string(path) + " of the expected type";
    return f && f->kind == kind ? f : nullptr;
  }
  const RosValue& v_;
  std::string where_;
  std::string error_;
};

// A stamp as ROS prints it: seconds since the epoch, to the nanosecond.
std::string StampText(int64_t ns) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%lld.%09lld s", static_cast<long long>(ns / 1000000000), static_cast<long long>(ns % 1000000000));
  return buf;
}

std::string Where(const std::string& topic, size_t index) {
  return "topic " + topic + ": message " + std::to_string(index);
}

// "/front/scan" -> "front_scan": a laser's name in the recording.
std::string LaserName(const std::string& topic) {
  std::string name;
  for (const char c : topic) {
    const char l = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if ((l >= 'a' && l <= 'z') || (l >= '0' && l <= '9') || l == '-') name += l;
    else if (!name.empty() && name.back() != '_') name += '_';
  }
  while (!name.empty() && name.back() == '_') name.pop_back();
  return name.empty() ? "laser" : name;
}

struct SampleFormat {
  std::string name;
  size_t bytes = 0;
};
std::optional<SampleFormat> FormatNamed(const std::string& name) {
  if (name == "S16LE") return SampleFormat{name, 2};
  if (name == "S32LE") return SampleFormat{name, 4};
  if (name == "F32LE") return SampleFormat{name, 4};
  return std::nullopt;
}

void ToFloat(const SampleFormat& f, const uint8_t* in, size_t samples, float* out) {
  if (f.name == "F32LE") {
    std::memcpy(out, in, samples * 4);
  } else if (f.name == "S32LE") {
    for (size_t i = 0; i < samples; ++i) {
      int32_t v;
      std::memcpy(&v, in + 4 * i, 4);
      out[i] = static_cast<float>(static_cast<double>(v) / 2147483648.0);
    }
  } else {
    for (size_t i = 0; i < samples; ++i) {
      int16_t v;
      std::memcpy(&v, in + 2 * i, 2);
      out[i] = static_cast<float>(v) / 32768.0f;
    }
  }
}

struct Transform {
  std::string parent;
  Eigen::Isometry3d child_to_parent = Eigen::Isometry3d::Identity();
};

struct ScanTopic {
  std::string topic, frame;
  size_t count = 0;
  int64_t first_ns = 0, last_ns = 0;
  int rays = 0;
  double angle_min = 0, increment = 0, range_max = 0;
  bool reversed = false;  // rays stored against the recording's counter-clockwise order
  int laser = -1;         // index in the setup's lasers
};

struct AudioMessage {
  int64_t stamp_ns = 0;
  size_t bytes = 0;
};

// Which connections are which: topics found by type when not named.
struct Topics {
  std::set<std::string> scans;
  std::string odom, audio, audio_info, map, tf_static, tf;
  bool odom_from_tf = false;
};

Result<std::string> PickTopic(const BagFile& bag, const std::string& named, const std::string& flag,
                              const std::vector<std::string>& types, bool required, const std::string& missing) {
  std::set<std::string> of_type;
  for (const auto& c : bag.connections())
    if (std::find(types.begin(), types.end(), c.type) != types.end()) of_type.insert(c.topic);
  auto list = [&] {
    std::string s;
    for (const auto& t : of_type) s += (s.empty() ? "" : ", ") + t;
    return s.empty() ? std::string("none") : s;
  };
  if (!named.empty()) {
    for (const auto& c : bag.connections())
      if (c.topic == named) {
        if (std::find(types.begin(), types.end(), c.type) == types.end())
          return Status::Error(flag + " " + named + ": is a " + c.type + " topic, expected " + types.front() +
                               " (the bag's: " + list() + ")");
        return named;
      }
    return Status::Error(flag + " " + named + ": the bag has no such topic (its " + types.front() + " topics: " + list() + ")");
  }
  if (of_type.size() > 1)
    return Status::Error("the bag has " + std::to_string(of_type.size()) + " " + types.front() + " topics (" + list() +
                         "): name one with " + flag);
  if (of_type.empty()) {
    if (required) return Status::Error(missing);
    return std::string();
  }
  return *of_type.begin();
}

}  // namespace

Result<BagImportSummary> ImportBag(const BagImportOptions& o) {
  auto opened = BagFile::Open(o.bag_path);
  if (!opened.ok()) return opened.status();
  BagFile& bag = **opened;
  const std::string& bag_path = bag.path();
  auto fail = [&](const std::string& why) { return Status::Error(bag_path + ": " + why); };

  // The topics.
  Topics topics;
  {
    std::set<std::string> scan_types;
    for (const auto& c : bag.connections())
      if (c.type == kLaserScan) scan_types.insert(c.topic);
    if (o.scan_topics.empty()) {
      topics.scans = scan_types;
    } else {
      for (const auto& t : o.scan_topics) {
        auto picked = PickTopic(bag, t, "--scan", {kLaserScan}, true, "");
        if (!picked.ok()) return fail(picked.message());
        topics.scans.insert(*picked);
      }
    }
    if (topics.scans.empty())
      return fail("no laser: the bag has no sensor_msgs/LaserScan topic (localisation needs one)");
    auto odom = PickTopic(bag, o.odom_topic, "--odom", {kOdometry}, false, "");
    if (!odom.ok()) return fail(odom.message());
    topics.odom = *odom;
    auto audio = PickTopic(bag, o.audio_topic, "--audio", {kAudioData, kAudioStamped}, true,
                           "no audio: the bag has no audio_common_msgs/AudioData or AudioDataStamped topic");
    if (!audio.ok()) return fail(audio.message());
    topics.audio = *audio;
    auto info = PickTopic(bag, o.audio_info_topic, "--audio-info", {kAudioInfo}, false, "");
    if (!info.ok()) return fail(info.message());
    topics.audio_info = *info;
    if (!o.map) {
      auto map = PickTopic(bag, "", "--map", {kOccupancyGrid}, true,
                           "no map: the bag has no nav_msgs/OccupancyGrid topic; give the site's with --map FILE.yaml");
      if (!map.ok()) return fail(map.message());
      topics.map = *map;
    }
    for (const auto& c : bag.connections())
      if (IsTf(c.type)) (c.topic == "/tf_static" ? topics.tf_static : topics.tf) = c.topic;
    topics.odom_from_tf = topics.odom.empty();
    if (topics.odom_from_tf && topics.tf.empty())
      return fail("no odometry: the bag has no nav_msgs/Odometry topic and no /tf (for " + o.odom_frame + " -> " +
                  o.base_frame + "); name one with --odom");
  }

  // Each connection's schema, parsed once.
  std::map<uint32_t, MessageSchema> schemas;
  for (const auto& c : bag.connections()) {
    const bool wanted = topics.scans.count(c.topic) || c.topic == topics.odom || c.topic == topics.audio ||
                        c.topic == topics.audio_info || c.topic == topics.map || IsTf(c.type);
    if (!wanted) continue;
    auto schema = MessageSchema::Parse(c.type, c.definition);
    if (!schema.ok()) return fail("topic " + c.topic + ": " + schema.message());
    schemas.emplace(c.id, std::move(schema).value());
  }
  std::map<std::string, size_t> index_on_topic;  // messages seen so far, per topic
  auto decode = [&](const BagMessage& m, RosValue& out, std::string& where) -> Status {
    where = Where(m.connection->topic, ++index_on_topic[m.connection->topic]);
    auto v = schemas.at(m.connection->id).Decode(m.data);
    if (!v.ok()) return fail(where + ": " + v.message());
    out = std::move(v).value();
    return OkStatus();
  };

  BagImportSummary summary;
  summary.audio_topic = topics.audio;
  const uint64_t bag_bytes = std::max<uint64_t>(bag.bytes(), 1);
  auto report = [&](double pass, uint64_t at) {
    if (o.progress) o.progress(0.5 * pass + 0.5 * static_cast<double>(at) / static_cast<double>(bag_bytes));
  };

  // Pass 1: everything but the bulk (audio samples, laser ranges): the
  // transforms, the odometry, the audio's format and clock, the lasers' layout.
  std::map<std::string, Transform> static_tf;  // by child frame
  std::vector<sensor::TimedPose> odometry_raw;  // stamps as recorded (ns since the epoch)
  std::vector<int64_t> odometry_ns;
  std::map<std::string, ScanTopic> scans;
  for (const auto& t : topics.scans) scans[t].topic = t;
  std::vector<AudioMessage> audio;
  std::optional<RosValue> audio_info, map_message;
  std::string audio_info_where;
  size_t skipped = 0;
  int64_t last_audio_ns = std::numeric_limits<int64_t>::min();
  Status pass1 = bag.ForEach(
      [&](const BagMessage& m) -> Status {
        const auto& c = *m.connection;
        if (!schemas.count(c.id)) {
          ++skipped;
          return OkStatus();
        }
        RosValue v;
        std::string where;
        SONOMAP_RETURN_IF_ERROR(decode(m, v, where));
        Fields f(v, where);
        if (IsTf(c.type)) {
          const RosValue* list = f.Items("transforms");
          if (!list) return fail(f.error());
          for (size_t i = 0; i < list->items.size(); ++i) {
            Fields t(list->items[i], where + ": transforms[" + std::to_string(i) + "]");
            const std::string parent = Frame(t.Text("header.frame_id")), child = Frame(t.Text("child_frame_id"));
            const int64_t stamp = t.Stamp("header.stamp");
            Eigen::Isometry3d x = Eigen::Isometry3d::Identity();
            x.translate(t.Vector("transform.translation"));
            x.rotate(t.Quaternion("transform.rotation").normalized());
            if (!t.ok()) return fail(t.error());
            if (topics.odom_from_tf && c.topic == topics.tf && parent == Frame(o.odom_frame) && child == Frame(o.base_frame)) {
              if (!odometry_ns.empty() && stamp <= odometry_ns.back())
                return fail(where + ": " + parent + " -> " + child + " stamped " + StampText(stamp) +
                            ", not after the previous one's " + StampText(odometry_ns.back()) + " (timestamps going back)");
              odometry_ns.push_back(stamp);
              odometry_raw.push_back({Time{}, Pose2{x.translation().x(), x.translation().y(), Yaw(Eigen::Quaterniond(x.rotation()))}});
            } else if (!static_tf.count(child) && !(parent == Frame(o.odom_frame) && child == Frame(o.base_frame))) {
              // /tf_static first; a transform only ever sent on /tf is taken as mounted where it first was.
              if (c.topic == topics.tf_static || !static_tf.count(child)) static_tf[child] = {parent, x};
            }
          }
        } else if (c.topic == topics.odom) {
          const int64_t stamp = f.Stamp("header.stamp");
          const Eigen::Vector3d p = f.Vector("pose.pose.position");
          const Eigen::Quaterniond q = f.Quaternion("pose.pose.orientation");
          if (!f.ok()) return fail(f.error());
          if (stamp == 0) return fail(where + ": header.stamp is 0 (not stamped)");
          if (!odometry_ns.empty() && stamp <= odometry_ns.back())
            return fail(where + ": stamped " + StampText(stamp) + ", not after the previous message's " +
                        StampText(odometry_ns.back()) + " (timestamps going back)");
          if (!p.allFinite() || !q.coeffs().allFinite() || q.norm() < 1e-6)
            return fail(where + ": pose.pose is not a finite position and orientation");
          odometry_ns.push_back(stamp);
          odometry_raw.push_back({Time{}, Pose2{p.x(), p.y(), Yaw(q.normalized())}});
        } else if (scans.count(c.topic)) {
          ScanTopic& s = scans[c.topic];
          const int64_t stamp = f.Stamp("header.stamp");
          const std::string frame = Frame(f.Text("header.frame_id"));
          const double angle_min = f.Number("angle_min"), increment = f.Number("angle_increment");
          const double range_max = f.Number("range_max");
          const RosValue* ranges = f.Array("ranges");
          if (!f.ok()) return fail(f.error());
          if (ranges->element != RosPrimitive::kFloat32) return fail(where + ": ranges is not float32[]");
          if (stamp == 0) return fail(where + ": header.stamp is 0 (not stamped)");
          if (s.count > 0 && stamp <= s.last_ns)
            return fail(where + ": stamped " + StampText(stamp) + ", not after the previous message's " +
                        StampText(s.last_ns) + " (timestamps going back)");
          const int rays = static_cast<int>(ranges->count);
          if (s.count == 0) {
            if (rays < 2 || rays > sensor::kMaxLaserRays)
              return fail(where + ": " + std::to_string(rays) + " ranges (expected 2 to " + std::to_string(sensor::kMaxLaserRays) + ")");
            if (!(std::isfinite(angle_min) && std::isfinite(increment) && increment != 0 &&
                  std::abs(increment) * (rays - 1) <= kTwoPi + 1e-6))
              return fail(where + ": angle_increment " + NumberText(increment) + " over " + std::to_string(rays) +
                          " rays is not a field of view up to 360 degrees");
            if (!(range_max > 0 && range_max <= sensor::kMaxLaserRange))
              return fail(where + ": range_max " + NumberText(range_max) + " (expected (0, 1000] m)");
            s.first_ns = stamp, s.frame = frame, s.rays = rays, s.angle_min = angle_min, s.increment = increment;
            s.range_max = range_max;
          } else if (rays != s.rays || frame != s.frame || std::abs(angle_min - s.angle_min) > 1e-6 ||
                     std::abs(increment - s.increment) > 1e-9) {
            return fail(where + ": " + std::to_string(rays) + " rays from " + NumberText(angle_min) + " rad in frame \"" +
                        frame + "\", message 1 had " + std::to_string(s.rays) + " from " + NumberText(s.angle_min) +
                        " rad in \"" + s.frame + "\" (a laser's layout must not change)");
          }
          s.range_max = std::max(s.range_max, std::min(range_max, sensor::kMaxLaserRange));
          s.last_ns = stamp;
          ++s.count;
        } else if (c.topic == topics.audio) {
          const RosValue* data = f.Array(c.type == kAudioStamped ? "audio.data" : "data");
          const int64_t stamp = c.type == kAudioStamped ? f.Stamp("header.stamp") : m.receipt_ns;
          if (!f.ok()) return fail(f.error());
          if (data->element != RosPrimitive::kUint8 && data->element != RosPrimitive::kInt8)
            return fail(where + ": data is not uint8[]");
          if (stamp <= last_audio_ns)
            return fail(where + ": stamped " + StampText(stamp) + ", not after the previous message's " +
                        StampText(last_audio_ns) + " (timestamps going back)");
          last_audio_ns = stamp;
          audio.push_back({stamp, data->count});
        } else if (c.topic == topics.audio_info) {
          if (audio_info) {
            Fields a(*audio_info, where);
            const bool same = a.Number("channels") == f.Number("channels") && a.Number("sample_rate") == f.Number("sample_rate") &&
                              a.Text("sample_format") == f.Text("sample_format");
            if (!same) return fail(where + ": the audio's format changed since " + audio_info_where);
          } else {
            audio_info = v;
            audio_info_where = where;
          }
        } else if (c.topic == topics.map) {
          map_message = std::move(v);
        }
        return OkStatus();
      },
      [&](uint64_t at) { report(0, at); });
  if (!pass1.ok()) return pass1;
  summary.messages_skipped = skipped;

  // The audio's format: AudioInfo's, checked against the array file.
  const double fs = o.array.sample_rate_hz;
  std::string format_name = o.audio_format;
  if (audio_info) {
    Fields a(*audio_info, audio_info_where);
    const int channels = static_cast<int>(a.Number("channels"));
    const double rate = a.Number("sample_rate");
    const std::string sample_format = a.Text("sample_format"), coding = a.Text("coding_format");
    if (!a.ok()) return fail(a.error());
    if (!coding.empty() && coding != "wave" && coding != "raw" && coding != "pcm")
      return fail(audio_info_where + ": coding_format \"" + coding + "\": only uncompressed audio (wave) can be imported");
    if (channels != o.device_channels)
      return fail(audio_info_where + ": the audio has " + std::to_string(channels) + " channels, the array file needs " +
                  std::to_string(o.device_channels));
    if (std::abs(rate - fs) > 1e-6)
      return fail(audio_info_where + ": the audio is sampled at " + NumberText(rate) + " Hz, the array file at " + NumberText(fs));
    if (!format_name.empty() && format_name != sample_format)
      return fail(audio_info_where + ": sample_format \"" + sample_format + "\", --audio-format says \"" + format_name + "\"");
    format_name = sample_format;
  } else if (format_name.empty()) {
    return fail("topic " + topics.audio + ": the bag has no audio_common_msgs/AudioInfo to say the samples' format; give "
                "--audio-format S16LE, S32LE or F32LE");
  }
  const auto format = FormatNamed(format_name);
  if (!format) return fail("sample_format \"" + format_name + "\": expected S16LE, S32LE or F32LE");
  summary.audio_format = format->name;
  const size_t frame_bytes = format->bytes * static_cast<size_t>(o.device_channels);
  if (audio.empty()) return fail("topic " + topics.audio + ": no messages");
  std::vector<int64_t> first_sample(audio.size());  // per message
  int64_t total_frames = 0;
  for (size_t i = 0; i < audio.size(); ++i) {
    if (audio[i].bytes % frame_bytes != 0)
      return fail(Where(topics.audio, i + 1) + ": " + std::to_string(audio[i].bytes) + " bytes is not a whole number of " +
                  std::to_string(o.device_channels) + "-channel " + format->name + " frames (" + std::to_string(frame_bytes) +
                  " bytes each): another channel count than the array file's?");
    first_sample[i] = total_frames;
    total_frames += static_cast<int64_t>(audio[i].bytes / frame_bytes);
  }
  if (total_frames == 0) return fail("topic " + topics.audio + ": no samples");

  // Lost audio: a message stamped later than its samples' place after the
  // one before it, by more than half a message (one lost message is a whole
  // one) and the stamps' jitter: 2 ms for a driver's stamps, 100 ms for the
  // times rosbag received unstamped messages. Drift is ppm of a message:
  // the nominal rate serves here. A recording holds no gap.
  const bool stamped = bag.connections().end() !=
                       std::find_if(bag.connections().begin(), bag.connections().end(),
                                    [&](const auto& c) { return c.topic == topics.audio && c.type == kAudioStamped; });
  // First the rate over the whole bag: another channel count than the
  // array's, or another rate, is far from 1 %, and says so before any gap.
  const double stamped_s = static_cast<double>(audio.back().stamp_ns - audio.front().stamp_ns) * 1e-9;
  const double counted_s = static_cast<double>(first_sample.back()) / fs;
  if (counted_s >= 1.0 && std::abs(stamped_s / counted_s - 1) > 0.01) {
    char buf[300];
    std::snprintf(buf, sizeof buf, "topic %s: its stamps span %.3f s for %.3f s of samples at %.0f Hz in %d channels: "
                  "not the array file's rate or channel count (to 1 %%)", topics.audio.c_str(), stamped_s, counted_s, fs,
                  o.device_channels);
    return fail(buf);
  }
  for (size_t i = 1; i < audio.size(); ++i) {
    const double between = static_cast<double>(audio[i].stamp_ns - audio[i - 1].stamp_ns) * 1e-9;
    const double counted = static_cast<double>(first_sample[i] - first_sample[i - 1]) / fs;
    if (between - counted > 0.5 * counted + (stamped ? 0.002 : 0.1))
      return fail(Where(topics.audio, i + 1) + ": stamped " + NumberText(std::round(10 * 1e3 * (between - counted)) / 10) +
                  " ms later than its "
                  "samples follow message " + std::to_string(i) + "'s: audio was lost there (a recording holds continuous "
                  "audio; import the stretches on either side, cut with `rosbag filter`)");
  }
  // The sound card's clock: stamp = a + b * sample, least squares (centred
  // for precision).
  double a = 0, b = 1.0 / fs;
  {
    const double n_mean = [&] { double s = 0; for (auto n : first_sample) s += static_cast<double>(n); return s / static_cast<double>(audio.size()); }();
    const int64_t t0 = audio.front().stamp_ns;
    double t_mean = 0;
    for (const auto& m : audio) t_mean += static_cast<double>(m.stamp_ns - t0) * 1e-9;
    t_mean /= static_cast<double>(audio.size());
    double sxx = 0, sxy = 0;
    for (size_t i = 0; i < audio.size(); ++i) {
      const double dx = static_cast<double>(first_sample[i]) - n_mean;
      sxx += dx * dx;
      sxy += dx * (static_cast<double>(audio[i].stamp_ns - t0) * 1e-9 - t_mean);
    }
    // Fewer than a second of messages cannot tell a drift from jitter.
    if (sxx > 0 && static_cast<double>(first_sample.back()) / fs >= 1.0) b = sxy / sxx;
    if (!(std::abs(b * fs - 1) < 0.01)) b = 1.0 / fs;  // jitter over a short bag: the nominal rate
    a = t_mean - b * n_mean;  // seconds after t0, the first stamp
    double sq = 0;
    for (size_t i = 0; i < audio.size(); ++i) {
      const double r = static_cast<double>(audio[i].stamp_ns - t0) * 1e-9 - (a + b * static_cast<double>(first_sample[i]));
      sq += r * r;
    }
    summary.clock_residual_ms = 1e3 * std::sqrt(sq / static_cast<double>(audio.size()));
    summary.clock_drift_ppm = (b * fs - 1) * 1e6;
    if (std::abs(summary.clock_drift_ppm) < 0.05) summary.clock_drift_ppm = 0;  // not "-0.0"
  }
  // The intercept, seconds after the first stamp (a double of the epoch's
  // seconds would round to 0.2 us).
  const int64_t start_ns = audio.front().stamp_ns + std::llround(a * 1e9);
  const double audio_s = static_cast<double>(total_frames) / fs;
  summary.audio_s = audio_s;
  summary.audio_messages = audio.size();
  // A system time on the audio's time line: seconds of samples since the first.
  const double seconds_per_sample_ratio = 1.0 / (b * fs);
  auto on_audio_clock = [&](int64_t stamp_ns) {
    return FromUnixNanos(start_ns) + FromSeconds(static_cast<double>(stamp_ns - start_ns) * 1e-9 * seconds_per_sample_ratio);
  };

  // The setup.
  seams::SensorSetup setup;
  setup.name = o.name.empty() ? std::filesystem::path(bag_path).stem().string() : o.name;
  setup.description = "import " + std::filesystem::path(bag_path).filename().string();
  setup.array = o.array;
  setup.processing = o.processing;
  setup.start_pose = o.start_pose;
  setup.start_time = FromUnixNanos(start_ns);
  setup.expected_duration_s = audio_s;
  if (o.map) {
    setup.map = *o.map;
    summary.map_source = "--map";
  } else {
    if (!map_message) return fail("topic " + topics.map + ": no messages");
    Fields m(*map_message, "topic " + topics.map);
    const int width = static_cast<int>(m.Number("info.width")), height = static_cast<int>(m.Number("info.height"));
    const double resolution = m.Number("info.resolution");
    const Eigen::Vector3d origin = m.Vector("info.origin.position");
    const Eigen::Quaterniond q = m.Quaternion("info.origin.orientation");
    const RosValue* data = m.Array("data");
    if (!m.ok()) return fail(m.error());
    if (!(width > 0 && height > 0 && static_cast<int64_t>(width) * height <= 100000000 && resolution > 0 && resolution < 100))
      return fail("topic " + topics.map + ": a map of " + std::to_string(width) + " x " + std::to_string(height) + " cells at " +
                  NumberText(resolution) + " m");
    if (data->count != static_cast<size_t>(width) * static_cast<size_t>(height))
      return fail("topic " + topics.map + ": " + std::to_string(data->count) + " cells of data for " + std::to_string(width) +
                  " x " + std::to_string(height));
    if (std::abs(Yaw(q.normalized())) > 1e-6) return fail("topic " + topics.map + ": a rotated map origin is not supported");
    OccupancyGrid grid(width, height, resolution, {origin.x(), origin.y()});
    // map_server's thresholds: occupied from 0.65, free up to 0.196.
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x) {
        const int v = static_cast<int8_t>(data->raw[static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x)]);
        grid.set({x, y}, v < 0 ? Cell::kUnknown : v >= 65 ? Cell::kOccupied : v <= 19 ? Cell::kFree : Cell::kUnknown);
      }
    setup.map = std::move(grid);
    summary.map_source = topics.map;
  }
  for (auto& [topic, s] : scans) {
    if (s.count == 0) return fail("topic " + topic + ": no messages");
    // The mounting: base frame -> the scan's frame, through /tf_static.
    Eigen::Isometry3d mount = Eigen::Isometry3d::Identity();
    std::string frame = s.frame;
    for (int hops = 0; frame != Frame(o.base_frame); ++hops) {
      auto it = static_tf.find(frame);
      if (it == static_tf.end() || hops > 64)
        return fail("topic " + topic + ": no transform from " + Frame(o.base_frame) + " to its frame \"" + s.frame +
                    "\" in /tf_static" + (frame != s.frame ? " (the chain stops at \"" + frame + "\")" : std::string()) +
                    "; the robot's frame is --base-frame");
      mount = it->second.child_to_parent * mount;
      frame = it->second.parent;
    }
    const Eigen::Vector3d up = mount.rotation() * Eigen::Vector3d::UnitZ();
    if (std::abs(up.z()) < std::cos(DegToRad(10)))
      return fail("topic " + topic + ": the laser is mounted " + NumberText(std::round(RadToDeg(std::acos(std::abs(up.z()))))) +
                  " degrees from level; a 2-D map needs a level scan");
    const Eigen::Vector3d forward = mount.rotation() * Eigen::Vector3d::UnitX();
    const double yaw = std::atan2(forward.y(), forward.x());
    const double flip = up.z() > 0 ? 1.0 : -1.0;  // upside down: its angles turn the other way
    const double step = flip * s.increment;       // per ray, counter-clockwise in the robot frame
    s.reversed = step < 0;
    sensor::LaserMounting l;
    l.name = LaserName(topic);
    for (const auto& other : setup.lasers)
      if (other.name == l.name) l.name += "_" + std::to_string(setup.lasers.size());
    l.rays = s.rays;
    l.fov = std::abs(step) * (s.rays - 1);
    l.pose = {mount.translation().x(), mount.translation().y(),
              WrapAngle(yaw + flip * s.angle_min + step * (s.rays - 1) / 2)};
    l.height = mount.translation().z();
    l.max_range = s.range_max;
    l.range_noise_std = 0;  // not known from a bag; only the simulator uses it
    l.rate_hz = s.count > 1 ? static_cast<double>(s.count - 1) / (static_cast<double>(s.last_ns - s.first_ns) * 1e-9) : 1.0;
    if (Status v = l.Validate("topic " + topic + ": "); !v.ok()) return fail(v.message());
    s.laser = static_cast<int>(setup.lasers.size());
    setup.lasers.push_back(l);
    summary.lasers.push_back({topic, l.name, s.count, s.rays, l.rate_hz});
  }

  // The odometry must cover the audio (the recording's rule, to 0.5 s).
  summary.odometry_source = topics.odom_from_tf ? "/tf " + Frame(o.odom_frame) + " -> " + Frame(o.base_frame) : topics.odom;
  if (odometry_ns.empty())
    return fail("no odometry: " + summary.odometry_source + " has no poses");
  const double odom_first = static_cast<double>(odometry_ns.front() - start_ns) * 1e-9;
  const double odom_last = static_cast<double>(odometry_ns.back() - start_ns) * 1e-9;
  if (odom_first > 0.5 || odom_last < audio_s - 0.5)
    return fail("the odometry (" + summary.odometry_source + ") runs from " + NumberText(odom_first) + " s to " +
                NumberText(odom_last) + " s of the audio, which lasts " + NumberText(audio_s) + " s: it must cover it to 0.5 s");

  auto writer = io::RecordingWriter::Create(o.out_dir, setup, o.replace_existing);
  if (!writer.ok()) return writer.status();
  // The odometry in the map frame at the start pose (the recording's
  // convention; only its motion is used).
  const Pose2 odom_to_map = o.start_pose * odometry_raw.front().pose.Inverse();
  for (size_t i = 0; i < odometry_raw.size(); ++i) {
    // Before the audio only the last pose is needed, to interpolate from.
    if (i + 1 < odometry_raw.size() && on_audio_clock(odometry_ns[i + 1]) <= setup.start_time) continue;
    const Time t = on_audio_clock(odometry_ns[i]);
    SONOMAP_RETURN_IF_ERROR((*writer)->WriteOdometry({t, odom_to_map * odometry_raw[i].pose}));
    ++summary.odometry_poses;
  }

  // Pass 2: the audio and the sweeps.
  index_on_topic.clear();
  std::vector<float> device, mics;
  std::vector<int> channel_map = o.channel_map;
  if (channel_map.empty())
    for (size_t i = 0; i < o.array.channels(); ++i) channel_map.push_back(static_cast<int>(i));
  const size_t q = o.array.channels();
  const Time end_time = setup.start_time + FromSeconds(audio_s);
  size_t audio_index = 0;
  std::vector<float> ranges;
  Status pass2 = bag.ForEach(
      [&](const BagMessage& m) -> Status {
        const auto& c = *m.connection;
        const bool is_audio = c.topic == topics.audio;
        auto scan = scans.find(c.topic);
        if (!is_audio && scan == scans.end()) return OkStatus();
        RosValue v;
        std::string where;
        SONOMAP_RETURN_IF_ERROR(decode(m, v, where));
        Fields f(v, where);
        if (is_audio) {
          const RosValue* data = f.Array(c.type == kAudioStamped ? "audio.data" : "data");
          if (!f.ok()) return fail(f.error());
          if (audio_index >= audio.size() || data->count != audio[audio_index].bytes)
            return fail(where + ": changed since the bag was first read");
          ++audio_index;
          const size_t frames = data->count / frame_bytes;
          device.resize(frames * static_cast<size_t>(o.device_channels));
          ToFloat(*format, data->raw.data(), device.size(), device.data());
          mics.resize(frames * q);
          for (size_t n = 0; n < frames; ++n)
            for (size_t i = 0; i < q; ++i)
              mics[n * q + i] = static_cast<float>(o.full_scale_pa) *
                                device[n * static_cast<size_t>(o.device_channels) + static_cast<size_t>(channel_map[i])];
          return (*writer)->WriteAudio(mics.data(), frames);
        }
        const ScanTopic& s = scan->second;
        const Time t = on_audio_clock(f.Stamp("header.stamp"));
        const double range_min = f.Number("range_min");
        const RosValue* values = f.Array("ranges");
        if (!f.ok()) return fail(f.error());
        if (t < setup.start_time || t > end_time) return OkStatus();  // outside the audio: no frame uses it
        ranges.resize(static_cast<size_t>(s.rays));
        for (int i = 0; i < s.rays; ++i) {
          float r;
          std::memcpy(&r, values->raw.data() + 4 * static_cast<size_t>(i), 4);
          // REP 117: outside [range_min, range_max] is no measurement.
          if (!(std::isfinite(r) && r >= range_min && r <= s.range_max)) r = std::numeric_limits<float>::infinity();
          ranges[static_cast<size_t>(s.reversed ? s.rays - 1 - i : i)] = r;
        }
        return (*writer)->WriteLaser(static_cast<size_t>(s.laser), t, ranges);
      },
      [&](uint64_t at) { report(1, at); });
  if (!pass2.ok()) return pass2;
  if (audio_index != audio.size()) return fail("topic " + topics.audio + ": changed since the bag was first read");
  SONOMAP_RETURN_IF_ERROR((*writer)->Close());
  return summary;
}

}  // namespace sonomap::bag
