#include "robot_agent/bag/ros_sensors.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>

namespace sonomap::bag {

namespace {

double Yaw(const Eigen::Quaterniond& q) {
  return std::atan2(2 * (q.w() * q.z() + q.x() * q.y()), 1 - 2 * (q.y() * q.y() + q.z() * q.z()));
}

// Every field read is looked up by name: a message whose definition lacks
// one is "another type than expected", named.
class Fields {
 public:
  Fields(const RosValue& v, std::string where) : v_(v), where_(std::move(where)) {}
  bool ok() const { return error_.empty(); }
  Status status() const { return ok() ? OkStatus() : Status::Error(error_); }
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
  Eigen::Vector3d Vector(const std::string& path) { return {Number(path + ".x"), Number(path + ".y"), Number(path + ".z")}; }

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

}  // namespace

bool IsTfType(const std::string& type) { return type == "tf2_msgs/TFMessage" || type == "tf/tfMessage"; }

std::string Where(const std::string& topic, size_t index) { return "topic " + topic + ": message " + std::to_string(index); }

std::string StampText(int64_t ns) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%lld.%09lld s", static_cast<long long>(ns / 1000000000), static_cast<long long>(ns % 1000000000));
  return buf;
}

std::string FrameId(std::string id) {
  while (!id.empty() && id.front() == '/') id.erase(0, 1);
  return id;
}

Status MessageDecoder::Add(const BagConnection& c) {
  auto schema = MessageSchema::Parse(c.type, c.definition);
  if (!schema.ok()) return Status::Error("topic " + c.topic + ": " + schema.message());
  schemas_.insert_or_assign(c.id, std::move(schema).value());
  return OkStatus();
}

Result<RosValue> MessageDecoder::Decode(const BagMessage& m, std::string& where) {
  where = Where(m.connection->topic, ++counts_[m.connection->topic]);
  auto it = schemas_.find(m.connection->id);
  if (it == schemas_.end()) return Status::Error(where + ": its connection was never described");
  auto v = it->second.Decode(m.data);
  if (!v.ok()) return Status::Error(where + ": " + v.message());
  return v;
}

Result<std::vector<RosTransform>> ReadTransforms(const RosValue& message, const std::string& where) {
  Fields f(message, where);
  const RosValue* list = f.Items("transforms");
  if (!list) return f.status();
  std::vector<RosTransform> out;
  for (size_t i = 0; i < list->items.size(); ++i) {
    Fields t(list->items[i], where + ": transforms[" + std::to_string(i) + "]");
    RosTransform r;
    r.parent = FrameId(t.Text("header.frame_id"));
    r.child = FrameId(t.Text("child_frame_id"));
    r.stamp_ns = t.Stamp("header.stamp");
    const Eigen::Vector3d p = t.Vector("transform.translation");
    const Eigen::Quaterniond q = t.Quaternion("transform.rotation");
    if (!t.ok()) return t.status();
    if (!p.allFinite() || !q.coeffs().allFinite() || q.norm() < 1e-6)
      return Status::Error(where + ": transforms[" + std::to_string(i) + "]: not a finite translation and rotation");
    r.child_to_parent.translate(p);
    r.child_to_parent.rotate(q.normalized());
    out.push_back(std::move(r));
  }
  return out;
}

Pose2 PlanarPose(const Eigen::Isometry3d& x) {
  return {x.translation().x(), x.translation().y(), std::atan2(x.rotation()(1, 0), x.rotation()(0, 0))};
}

void TransformTree::Add(const RosTransform& t, bool from_static) {
  auto it = by_child_.find(t.child);
  if (it == by_child_.end() || (from_static && !it->second.from_static))
    by_child_[t.child] = {t.parent, t.child_to_parent, from_static};
}

Result<Eigen::Isometry3d> TransformTree::Mount(const std::string& base_frame, const std::string& frame) const {
  Eigen::Isometry3d mount = Eigen::Isometry3d::Identity();
  std::string at = FrameId(frame);
  const std::string base = FrameId(base_frame);
  for (int hops = 0; at != base; ++hops) {
    auto it = by_child_.find(at);
    if (it == by_child_.end() || hops > 64)
      return Status::Error("no transform from " + base + " to frame \"" + frame + "\" in /tf_static" +
                           (at != FrameId(frame) ? " (the chain stops at \"" + at + "\")" : std::string()) +
                           "; the robot's frame is --base-frame");
    mount = it->second.child_to_parent * mount;
    at = it->second.parent;
  }
  return mount;
}

Result<RosPose> ReadOdometry(const RosValue& message, const std::string& where) {
  Fields f(message, where);
  RosPose out;
  out.stamp_ns = f.Stamp("header.stamp");
  const Eigen::Vector3d p = f.Vector("pose.pose.position");
  const Eigen::Quaterniond q = f.Quaternion("pose.pose.orientation");
  if (!f.ok()) return f.status();
  if (out.stamp_ns == 0) return Status::Error(where + ": header.stamp is 0 (not stamped)");
  if (!p.allFinite() || !q.coeffs().allFinite() || q.norm() < 1e-6)
    return Status::Error(where + ": pose.pose is not a finite position and orientation");
  out.pose = {p.x(), p.y(), Yaw(q.normalized())};
  return out;
}

Result<RosScan> ReadScan(const RosValue& message, const std::string& where) {
  Fields f(message, where);
  RosScan s;
  s.stamp_ns = f.Stamp("header.stamp");
  s.frame = FrameId(f.Text("header.frame_id"));
  s.angle_min = f.Number("angle_min");
  s.increment = f.Number("angle_increment");
  s.range_min = f.Number("range_min");
  s.range_max = f.Number("range_max");
  const RosValue* ranges = f.Array("ranges");
  if (!f.ok()) return f.status();
  if (ranges->element != RosPrimitive::kFloat32) return Status::Error(where + ": ranges is not float32[]");
  if (s.stamp_ns == 0) return Status::Error(where + ": header.stamp is 0 (not stamped)");
  s.rays = static_cast<int>(std::min<size_t>(ranges->count, sensor::kMaxLaserRays + 1));
  s.ranges = ranges->raw.data();
  return s;
}

Result<LaserLayout> MountLaser(const std::string& name, const RosScan& s, const Eigen::Isometry3d& mount, const std::string& where) {
  if (s.rays < 2 || s.rays > sensor::kMaxLaserRays)
    return Status::Error(where + ": " + std::to_string(s.rays) + " ranges (expected 2 to " + std::to_string(sensor::kMaxLaserRays) + ")");
  if (!(std::isfinite(s.angle_min) && std::isfinite(s.increment) && s.increment != 0 &&
        std::abs(s.increment) * (s.rays - 1) <= kTwoPi + 1e-6))
    return Status::Error(where + ": angle_increment " + NumberText(s.increment) + " over " + std::to_string(s.rays) +
                         " rays is not a field of view up to 360 degrees");
  if (!(s.range_max > 0 && s.range_max <= sensor::kMaxLaserRange))
    return Status::Error(where + ": range_max " + NumberText(s.range_max) + " (expected (0, 1000] m)");
  const Eigen::Vector3d up = mount.rotation() * Eigen::Vector3d::UnitZ();
  if (std::abs(up.z()) < std::cos(DegToRad(10)))
    return Status::Error(where + ": the laser is mounted " + NumberText(std::round(RadToDeg(std::acos(std::abs(up.z()))))) +
                         " degrees from level; a 2-D map needs a level scan");
  const Eigen::Vector3d forward = mount.rotation() * Eigen::Vector3d::UnitX();
  const double yaw = std::atan2(forward.y(), forward.x());
  const double flip = up.z() > 0 ? 1.0 : -1.0;  // upside down: its angles turn the other way
  const double step = flip * s.increment;       // per ray, counter-clockwise in the robot frame
  LaserLayout layout;
  layout.reversed = step < 0;
  layout.first = s;
  layout.first.ranges = nullptr;
  sensor::LaserMounting& l = layout.mounting;
  l.name = name;
  l.rays = s.rays;
  l.fov = std::abs(step) * (s.rays - 1);
  l.pose = {mount.translation().x(), mount.translation().y(), WrapAngle(yaw + flip * s.angle_min + step * (s.rays - 1) / 2)};
  l.height = mount.translation().z();
  l.max_range = s.range_max;
  l.range_noise_std = 0;  // not in a scan; only the simulator uses it
  if (Status v = l.Validate(where + ": "); !v.ok()) return v;
  return layout;
}

Status CheckSameLayout(const RosScan& f, const RosScan& s, const std::string& where) {
  if (s.rays != f.rays || s.frame != f.frame || std::abs(s.angle_min - f.angle_min) > 1e-6 ||
      std::abs(s.increment - f.increment) > 1e-9)
    return Status::Error(where + ": " + std::to_string(s.rays) + " rays from " + NumberText(s.angle_min) + " rad in frame \"" +
                         s.frame + "\", the first scan had " + std::to_string(f.rays) + " from " + NumberText(f.angle_min) +
                         " rad in \"" + f.frame + "\" (a laser's layout must not change)");
  return OkStatus();
}

void ToRanges(const LaserLayout& layout, const RosScan& s, std::vector<float>& out) {
  const auto rays = static_cast<size_t>(s.rays);
  out.resize(rays);
  const double range_max = std::min(s.range_max, layout.mounting.max_range);
  for (size_t i = 0; i < rays; ++i) {
    float r;
    std::memcpy(&r, s.ranges + 4 * i, 4);
    if (!(std::isfinite(r) && r >= s.range_min && r <= range_max)) r = std::numeric_limits<float>::infinity();
    out[layout.reversed ? rays - 1 - i : i] = r;
  }
}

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

Result<RosAudio> ReadAudio(const RosValue& message, const std::string& type, int64_t receipt_ns, const std::string& where) {
  Fields f(message, where);
  const bool stamped = type == kAudioStampedType;
  const RosValue* data = f.Array(stamped ? "audio.data" : "data");
  RosAudio out;
  out.stamp_ns = stamped ? f.Stamp("header.stamp") : receipt_ns;
  out.stamped = stamped;
  if (!f.ok()) return f.status();
  if (data->element != RosPrimitive::kUint8 && data->element != RosPrimitive::kInt8)
    return Status::Error(where + ": data is not uint8[]");
  if (out.stamp_ns <= 0) return Status::Error(where + ": header.stamp is 0 (not stamped)");
  out.data = std::span(data->raw.data(), data->raw.size());
  return out;
}

Result<RosAudioInfo> ReadAudioInfo(const RosValue& message, const std::string& where) {
  Fields f(message, where);
  RosAudioInfo info;
  info.channels = static_cast<int>(f.Number("channels"));
  info.sample_rate_hz = f.Number("sample_rate");
  info.sample_format = f.Text("sample_format");
  info.coding_format = f.Text("coding_format");
  if (!f.ok()) return f.status();
  return info;
}

std::optional<AudioFormat> AudioFormatNamed(const std::string& name) {
  if (name == "S16LE") return AudioFormat{name, 2};
  if (name == "S32LE" || name == "F32LE") return AudioFormat{name, 4};
  return std::nullopt;
}

Result<AudioFormat> ChooseAudioFormat(const std::optional<RosAudioInfo>& info, const std::string& where, const std::string& flag,
                                      int device_channels, double rate_hz, const std::string& topic) {
  std::string name = flag;
  if (info) {
    const std::string& coding = info->coding_format;
    if (!coding.empty() && coding != "wave" && coding != "raw" && coding != "pcm")
      return Status::Error(where + ": coding_format \"" + coding + "\": only uncompressed audio (wave) can be read");
    if (info->channels != device_channels)
      return Status::Error(where + ": the audio has " + std::to_string(info->channels) + " channels, the array file needs " +
                           std::to_string(device_channels));
    if (std::abs(info->sample_rate_hz - rate_hz) > 1e-6)
      return Status::Error(where + ": the audio is sampled at " + NumberText(info->sample_rate_hz) + " Hz, the array file at " +
                           NumberText(rate_hz));
    if (!name.empty() && name != info->sample_format)
      return Status::Error(where + ": sample_format \"" + info->sample_format + "\", --audio-format says \"" + name + "\"");
    name = info->sample_format;
  } else if (name.empty()) {
    return Status::Error("topic " + topic + ": no audio_common_msgs/AudioInfo says the samples' format; give "
                         "--audio-format S16LE, S32LE or F32LE");
  }
  const auto format = AudioFormatNamed(name);
  if (!format) return Status::Error("sample_format \"" + name + "\": expected S16LE, S32LE or F32LE");
  return *format;
}

void ToPascals(const AudioFormat& format, std::span<const uint8_t> data, int device_channels, const std::vector<int>& channel_map,
               size_t microphones, double full_scale_pa, std::vector<float>& out) {
  const auto channels = static_cast<size_t>(device_channels);
  const size_t frames = data.size() / (format.bytes * channels);
  out.resize(frames * microphones);
  const auto scale = static_cast<float>(full_scale_pa);
  for (size_t n = 0; n < frames; ++n)
    for (size_t m = 0; m < microphones; ++m) {
      const size_t c = channel_map.empty() ? m : static_cast<size_t>(channel_map[m]);
      const uint8_t* p = data.data() + (n * channels + c) * format.bytes;
      float v;
      if (format.name == "F32LE") {
        std::memcpy(&v, p, 4);
      } else if (format.name == "S32LE") {
        int32_t s;
        std::memcpy(&s, p, 4);
        v = static_cast<float>(static_cast<double>(s) / 2147483648.0);
      } else {
        int16_t s;
        std::memcpy(&s, p, 2);
        v = static_cast<float>(s) / 32768.0f;
      }
      out[n * microphones + m] = scale * v;
    }
}

Result<OccupancyGrid> ReadMap(const RosValue& message, const std::string& where) {
  Fields m(message, where);
  const int width = static_cast<int>(m.Number("info.width")), height = static_cast<int>(m.Number("info.height"));
  const double resolution = m.Number("info.resolution");
  const Eigen::Vector3d origin = m.Vector("info.origin.position");
  const Eigen::Quaterniond q = m.Quaternion("info.origin.orientation");
  const RosValue* data = m.Array("data");
  if (!m.ok()) return m.status();
  if (!(width > 0 && height > 0 && static_cast<int64_t>(width) * height <= 100000000 && resolution > 0 && resolution < 100 &&
        origin.allFinite()))
    return Status::Error(where + ": a map of " + std::to_string(width) + " x " + std::to_string(height) + " cells at " +
                         NumberText(resolution) + " m");
  if (data->count != static_cast<size_t>(width) * static_cast<size_t>(height) || data->raw.size() != data->count)
    return Status::Error(where + ": " + std::to_string(data->count) + " cells of data for " + std::to_string(width) + " x " +
                         std::to_string(height));
  if (!q.coeffs().allFinite() || q.norm() < 1e-6 || std::abs(Yaw(q.normalized())) > 1e-6)
    return Status::Error(where + ": a rotated map origin is not supported");
  OccupancyGrid grid(width, height, resolution, {origin.x(), origin.y()});
  // map_server's thresholds: occupied from 0.65, free up to 0.196.
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const int v = static_cast<int8_t>(data->raw[static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x)]);
      grid.set({x, y}, v < 0 ? Cell::kUnknown : v >= 65 ? Cell::kOccupied : v <= 19 ? Cell::kFree : Cell::kUnknown);
    }
  return grid;
}

}  // namespace sonomap::bag
