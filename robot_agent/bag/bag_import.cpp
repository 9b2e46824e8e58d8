#include "robot_agent/bag/bag_import.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <set>

#include "common/time.h"
#include "robot_agent/bag/bag_file.h"
#include "robot_agent/bag/ros_message.h"
#include "robot_agent/bag/ros_sensors.h"
#include "robot_agent/io/recording.h"
#include "robot_agent/seams/sensor_source.h"

namespace sonomap::bag {

namespace {

struct ScanTopic {
  std::string topic;
  size_t count = 0;
  int64_t last_ns = 0;
  std::optional<RosScan> first;  // its layout (ranges not kept); range_max the largest seen
  std::optional<LaserLayout> layout;
  int laser = -1;  // index in the setup's lasers
};

struct AudioMessage {
  int64_t stamp_ns = 0;
  size_t bytes = 0;
  bool stamped = true;  // RosAudio::stamped
};

// Which connections are which: topics found by type when not named.
struct Topics {
  std::set<std::string> scans;
  std::string odom, audio, audio_info, map;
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
  if (o.scan_topics.empty()) {
    for (const auto& c : bag.connections())
      if (c.type == kLaserScanType) topics.scans.insert(c.topic);
  } else {
    for (const auto& t : o.scan_topics) {
      auto picked = PickTopic(bag, t, "--scan", {kLaserScanType}, true, "");
      if (!picked.ok()) return fail(picked.message());
      topics.scans.insert(*picked);
    }
  }
  if (topics.scans.empty()) return fail("no laser: the bag has no sensor_msgs/LaserScan topic (localisation needs one)");
  auto odom = PickTopic(bag, o.odom_topic, "--odom", {kOdometryType}, false, "");
  if (!odom.ok()) return fail(odom.message());
  topics.odom = *odom;
  auto audio_topic = PickTopic(bag, o.audio_topic, "--audio", {kAudioDataType, kAudioStampedType}, true,
                               "no audio: the bag has no audio_common_msgs/AudioData or AudioDataStamped topic");
  if (!audio_topic.ok()) return fail(audio_topic.message());
  topics.audio = *audio_topic;
  auto info_topic = PickTopic(bag, o.audio_info_topic, "--audio-info", {kAudioInfoType}, false, "");
  if (!info_topic.ok()) return fail(info_topic.message());
  topics.audio_info = *info_topic;
  if (!o.map) {
    auto map = PickTopic(bag, "", "--map", {kOccupancyGridType}, true,
                         "no map: the bag has no nav_msgs/OccupancyGrid topic; give the site's with --map FILE.yaml");
    if (!map.ok()) return fail(map.message());
    topics.map = *map;
  }
  topics.odom_from_tf = topics.odom.empty();
  bool has_tf = false;
  for (const auto& c : bag.connections()) has_tf |= IsTfType(c.type) && c.topic == "/tf";
  if (topics.odom_from_tf && !has_tf)
    return fail("no odometry: the bag has no nav_msgs/Odometry topic and no /tf (for " + FrameId(o.odom_frame) + " -> " +
                FrameId(o.base_frame) + "); name one with --odom");
  const std::string odom_frame = FrameId(o.odom_frame), base_frame = FrameId(o.base_frame);

  MessageDecoder decoder;
  for (const auto& c : bag.connections())
    if (topics.scans.count(c.topic) || c.topic == topics.odom || c.topic == topics.audio || c.topic == topics.audio_info ||
        c.topic == topics.map || IsTfType(c.type))
      if (Status s = decoder.Add(c); !s.ok()) return fail(s.message());

  BagImportSummary summary;
  summary.audio_topic = topics.audio;
  const uint64_t bag_bytes = std::max<uint64_t>(bag.bytes(), 1);
  auto report = [&](double pass, uint64_t at) {
    if (o.progress) o.progress(0.5 * pass + 0.5 * static_cast<double>(at) / static_cast<double>(bag_bytes));
  };
  auto going_back = [&](const std::string& where, int64_t stamp, int64_t previous) {
    return fail(where + ": stamped " + StampText(stamp) + ", not after the previous message's " + StampText(previous) +
                " (timestamps going back)");
  };

  // Pass 1: everything but the bulk (audio samples, laser ranges): the
  // mounts, the odometry, the audio's format and clock, the lasers' layout.
  TransformTree mounts;
  std::vector<RosPose> odometry;  // stamps as recorded
  std::map<std::string, ScanTopic> scans;
  for (const auto& t : topics.scans) scans[t].topic = t;
  std::vector<AudioMessage> audio;
  std::optional<RosAudioInfo> audio_info;
  std::optional<OccupancyGrid> bag_map;
  std::string audio_info_where;
  size_t skipped = 0;
  Status pass1 = bag.ForEach(
      [&](const BagMessage& m) -> Status {
        const auto& c = *m.connection;
        if (!decoder.Has(c.id)) {
          ++skipped;
          return OkStatus();
        }
        std::string where;
        auto v = decoder.Decode(m, where);
        if (!v.ok()) return fail(v.message());
        if (IsTfType(c.type)) {
          auto transforms = ReadTransforms(*v, where);
          if (!transforms.ok()) return fail(transforms.message());
          for (const auto& t : *transforms) {
            if (t.parent == odom_frame && t.child == base_frame) {
              if (!topics.odom_from_tf || c.topic != "/tf") continue;
              if (!odometry.empty() && t.stamp_ns <= odometry.back().stamp_ns)
                return going_back(where, t.stamp_ns, odometry.back().stamp_ns);
              odometry.push_back({t.stamp_ns, PlanarPose(t.child_to_parent)});
            } else {
              mounts.Add(t, c.topic == "/tf_static");
            }
          }
        } else if (c.topic == topics.odom) {
          auto pose = ReadOdometry(*v, where);
          if (!pose.ok()) return fail(pose.message());
          if (!odometry.empty() && pose->stamp_ns <= odometry.back().stamp_ns)
            return going_back(where, pose->stamp_ns, odometry.back().stamp_ns);
          odometry.push_back(*pose);
        } else if (scans.count(c.topic)) {
          ScanTopic& s = scans[c.topic];
          auto scan = ReadScan(*v, where);
          if (!scan.ok()) return fail(scan.message());
          if (s.count > 0 && scan->stamp_ns <= s.last_ns) return going_back(where, scan->stamp_ns, s.last_ns);
          if (!s.first) {
            s.first = *scan;
            s.first->ranges = nullptr;
          } else if (Status same = CheckSameLayout(*s.first, *scan, where); !same.ok()) {
            return fail(same.message());
          }
          s.first->range_max = std::max(s.first->range_max, std::min(scan->range_max, sensor::kMaxLaserRange));
          s.last_ns = scan->stamp_ns;
          ++s.count;
        } else if (c.topic == topics.audio) {
          auto a = ReadAudio(*v, c.type, m.receipt_ns, where);
          if (!a.ok()) return fail(a.message());
          if (!audio.empty() && a->stamp_ns <= audio.back().stamp_ns) return going_back(where, a->stamp_ns, audio.back().stamp_ns);
          audio.push_back({a->stamp_ns, a->data.size(), a->stamped});
        } else if (c.topic == topics.audio_info) {
          auto info = ReadAudioInfo(*v, where);
          if (!info.ok()) return fail(info.message());
          if (!audio_info) {
            audio_info = *info;
            audio_info_where = where;
          } else if (!info->SameFormat(*audio_info)) {
            return fail(where + ": the audio's format changed since " + audio_info_where);
          }
        } else if (c.topic == topics.map) {
          auto grid = ReadMap(*v, where);
          if (!grid.ok()) return fail(grid.message());
          bag_map = std::move(grid).value();
        }
        return OkStatus();
      },
      [&](uint64_t at) { report(0, at); });
  if (!pass1.ok()) return pass1;
  summary.messages_skipped = skipped;

  // The audio: its format, then its clock.
  const double fs = o.array_file.array.sample_rate_hz;
  auto format = ChooseAudioFormat(audio_info, audio_info_where, o.audio_format, o.array_file.device_channels, fs, topics.audio);
  if (!format.ok()) return fail(format.message());
  summary.audio_format = format->name;
  const size_t frame_bytes = format->bytes * static_cast<size_t>(o.array_file.device_channels);
  if (audio.empty()) return fail("topic " + topics.audio + ": no messages");
  std::vector<int64_t> first_sample(audio.size());  // per message
  int64_t total_frames = 0;
  for (size_t i = 0; i < audio.size(); ++i) {
    if (audio[i].bytes % frame_bytes != 0)
      return fail(Where(topics.audio, i + 1) + ": " + std::to_string(audio[i].bytes) + " bytes is not a whole number of " +
                  std::to_string(o.array_file.device_channels) + "-channel " + format->name + " frames (" + std::to_string(frame_bytes) +
                  " bytes each): another channel count than the array file's?");
    first_sample[i] = total_frames;
    total_frames += static_cast<int64_t>(audio[i].bytes / frame_bytes);
  }
  if (total_frames == 0) return fail("topic " + topics.audio + ": no samples");

  // First the rate over the whole bag: another channel count than the
  // array's, or another rate, is far from 1 %, and says so before any gap.
  const double stamped_s = static_cast<double>(audio.back().stamp_ns - audio.front().stamp_ns) * 1e-9;
  const double counted_s = static_cast<double>(first_sample.back()) / fs;
  if (counted_s >= 1.0 && std::abs(stamped_s / counted_s - 1) > 0.01) {
    char buf[300];
    std::snprintf(buf, sizeof buf, "topic %s: its stamps span %.3f s for %.3f s of samples at %.0f Hz in %d channels: "
                  "not the array file's rate or channel count (to 1 %%)", topics.audio.c_str(), stamped_s, counted_s, fs,
                  o.array_file.device_channels);
    return fail(buf);
  }
  // Lost audio: a message stamped later than its samples' place after the
  // one before it, by more than half a message (one lost message is a whole
  // one) and the stamps' jitter: 2 ms for a driver's stamps, 100 ms for the
  // times rosbag received unstamped messages. Drift is ppm of a message:
  // the nominal rate serves here. A recording holds no gap.
  for (size_t i = 1; i < audio.size(); ++i) {
    const double between = static_cast<double>(audio[i].stamp_ns - audio[i - 1].stamp_ns) * 1e-9;
    const double counted = static_cast<double>(first_sample[i] - first_sample[i - 1]) / fs;
    if (between - counted > 0.5 * counted + (audio[i].stamped ? 0.002 : 0.1))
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
  setup.array = o.array_file.array;
  setup.processing = o.array_file.processing;
  setup.start_pose = o.start_pose;
  setup.start_time = FromUnixNanos(start_ns);
  setup.expected_duration_s = audio_s;
  if (o.map) {
    setup.map = *o.map;
    summary.map_source = "--map";
  } else {
    if (!bag_map) return fail("topic " + topics.map + ": no messages");
    setup.map = std::move(*bag_map);
    summary.map_source = topics.map;
  }
  for (auto& [topic, s] : scans) {
    if (s.count == 0) return fail("topic " + topic + ": no messages");
    auto mount = mounts.Mount(base_frame, s.first->frame);
    if (!mount.ok()) return fail("topic " + topic + ": " + mount.message());
    std::string name = LaserName(topic);
    for (const auto& other : setup.lasers)
      if (other.name == name) name += "_" + std::to_string(setup.lasers.size());
    auto layout = MountLaser(name, *s.first, *mount, "topic " + topic);
    if (!layout.ok()) return fail(layout.message());
    layout->mounting.rate_hz =
        s.count > 1 ? static_cast<double>(s.count - 1) / (static_cast<double>(s.last_ns - s.first->stamp_ns) * 1e-9) : 1.0;
    if (Status v = layout->mounting.Validate("topic " + topic + ": "); !v.ok()) return fail(v.message());
    s.laser = static_cast<int>(setup.lasers.size());
    setup.lasers.push_back(layout->mounting);
    summary.lasers.push_back({topic, name, s.count, s.first->rays, layout->mounting.rate_hz});
    s.layout = std::move(layout).value();
  }

  // The odometry must cover the audio (the recording's rule, to 0.5 s).
  summary.odometry_source = topics.odom_from_tf ? "/tf " + odom_frame + " -> " + base_frame : topics.odom;
  if (odometry.empty())
    return fail("no odometry: " + summary.odometry_source + " has no poses");
  const double odom_first = static_cast<double>(odometry.front().stamp_ns - start_ns) * 1e-9;
  const double odom_last = static_cast<double>(odometry.back().stamp_ns - start_ns) * 1e-9;
  if (odom_first > 0.5 || odom_last < audio_s - 0.5)
    return fail("the odometry (" + summary.odometry_source + ") runs from " + NumberText(odom_first) + " s to " +
                NumberText(odom_last) + " s of the audio, which lasts " + NumberText(audio_s) + " s: it must cover it to 0.5 s");

  auto writer = io::RecordingWriter::Create(o.out_dir, setup, o.replace_existing);
  if (!writer.ok()) return writer.status();
  // The odometry in the map frame at the start pose (the recording's
  // convention; only its motion is used).
  const Pose2 odom_to_map = o.start_pose * odometry.front().pose.Inverse();
  for (size_t i = 0; i < odometry.size(); ++i) {
    // Before the audio only the last pose is needed, to interpolate from.
    if (i + 1 < odometry.size() && on_audio_clock(odometry[i + 1].stamp_ns) <= setup.start_time) continue;
    SONOMAP_RETURN_IF_ERROR((*writer)->WriteOdometry({on_audio_clock(odometry[i].stamp_ns), odom_to_map * odometry[i].pose}));
    ++summary.odometry_poses;
  }

  // Pass 2: the audio and the sweeps.
  decoder.Restart();
  std::vector<float> mics, ranges;
  const Time end_time = setup.start_time + FromSeconds(audio_s);
  size_t audio_index = 0;
  Status pass2 = bag.ForEach(
      [&](const BagMessage& m) -> Status {
        const auto& c = *m.connection;
        const bool is_audio = c.topic == topics.audio;
        auto scan_topic = scans.find(c.topic);
        if (!decoder.Has(c.id)) return OkStatus();
        std::string where;
        auto v = decoder.Decode(m, where);  // every decoded topic, so that the counts stay the message indices
        if (!v.ok()) return fail(v.message());
        if (is_audio) {
          auto a = ReadAudio(*v, c.type, m.receipt_ns, where);
          if (!a.ok()) return fail(a.message());
          if (audio_index >= audio.size() || a->data.size() != audio[audio_index].bytes)
            return fail(where + ": changed since the bag was first read");
          ++audio_index;
          ToPascals(*format, a->data, o.array_file.device_channels, o.array_file.channel_map, o.array_file.array.channels(), o.array_file.full_scale_pa, mics);
          return (*writer)->WriteAudio(mics.data(), mics.size() / o.array_file.array.channels());
        }
        if (scan_topic == scans.end()) return OkStatus();
        const ScanTopic& s = scan_topic->second;
        auto scan = ReadScan(*v, where);
        if (!scan.ok()) return fail(scan.message());
        const Time t = on_audio_clock(scan->stamp_ns);
        if (t < setup.start_time || t > end_time) return OkStatus();  // outside the audio: no frame uses it
        ToRanges(*s.layout, *scan, ranges);
        return (*writer)->WriteLaser(static_cast<size_t>(s.laser), t, ranges);
      },
      [&](uint64_t at) { report(1, at); });
  if (!pass2.ok()) return pass2;
  if (audio_index != audio.size()) return fail("topic " + topics.audio + ": changed since the bag was first read");
  SONOMAP_RETURN_IF_ERROR((*writer)->Close());
  return summary;
}

}  // namespace sonomap::bag
