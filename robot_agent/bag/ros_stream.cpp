#include "robot_agent/bag/ros_stream.h"

#include <poll.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>

#include "common/time.h"

namespace sonomap::bag {

namespace {

constexpr uint64_t kMaxRecordBytes = uint64_t{256} << 20;  // a message larger than any sensor's
constexpr double kMaxQueuedAudioS = 10;                    // before the setup is known
constexpr size_t kMaxEarlyOdometry = 1000;

uint32_t LoadU32(const uint8_t* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}

}  // namespace

RosStreamSource::RosStreamSource(RosStreamOptions options)
    : options_(std::move(options)), clock_(options_.array_file.array.sample_rate_hz) {}

void RosStreamSource::Log(const std::string& line) const {
  if (options_.log)
    options_.log(line);
  else
    std::fprintf(stderr, "%s\n", line.c_str());
}

Result<std::unique_ptr<RosStreamSource>> RosStreamSource::Open(RosStreamOptions options) {
  if (!options.input) return Status::Error("no input");
  if (options.scan_topics.empty()) return Status::Error("--scan: at least one laser topic");
  if (options.open_audio) options.audio_topic = options.audio_info_topic = "";  // not from the stream
  else if (options.audio_topic.empty()) return Status::Error("--audio: the audio topic");
  if (!options.open_audio && options.audio_info_topic.empty() && options.audio_format.empty())
    return Status::Error("--audio-info TOPIC or --audio-format F: the audio's sample format comes from one of them");
  std::unique_ptr<RosStreamSource> s(new RosStreamSource(std::move(options)));
  const RosStreamOptions& o = s->options_;
  const std::string magic(kRosStreamMagic);
  std::string head(magic.size(), '\0');
  auto got = s->ReadExact(reinterpret_cast<uint8_t*>(head.data()), head.size());
  if (!got.ok() || !*got || head != magic)
    return Status::Error(o.label + ": not a sonomap-ros-stream/1 (it does not start with \"#SONOMAP-ROS-STREAM/1\"): "
                         "the ROS node (ros/sonomap_ros) writes it");
  s->setup_.name = o.name;
  s->setup_.description = "ros " + o.name;
  s->setup_.array = o.array_file.array;
  s->setup_.processing = o.array_file.processing;
  s->setup_.map = o.map;
  s->setup_.start_pose = o.start_pose;
  for (const auto& t : o.scan_topics) s->first_scan_[t] = std::nullopt;
  if (o.audio_info_topic.empty() && !o.open_audio) {
    auto format = ChooseAudioFormat(std::nullopt, "", o.audio_format, o.array_file.device_channels, o.array_file.array.sample_rate_hz, o.audio_topic);
    if (!format.ok()) return format.status();
    s->format_ = *format;
  }
  BagMessage m;
  while (!s->SetupKnown() || (!o.open_audio && s->audio_.empty())) {
    auto more = s->ReadMessage(m);
    if (!more.ok()) return more.status();
    if (!*more) return Status::Error(o.label + ": the stream ended before the run could start: still waiting for " + s->Missing());
    SONOMAP_RETURN_IF_ERROR(s->Take(m));
  }
  // Lasers in the order of --scan.
  for (const auto& t : o.scan_topics) {
    s->laser_index_[t] = static_cast<int>(s->setup_.lasers.size());
    s->setup_.lasers.push_back(s->layouts_.at(t).mounting);
  }
  if (o.open_audio) {
    auto audio = o.open_audio();
    if (!audio.ok()) return audio.status();
    s->audio_source_ = std::move(audio).value();
    s->setup_.start_time = s->audio_source_->setup().start_time;
  } else {
    s->setup_.start_time = FromUnixNanos(s->audio_.front().stamp_ns);
  }
  // Odometry from before the start: the last pose is enough to interpolate from.
  auto& odometry = s->pending_.odometry;
  while (odometry.size() > 1 && odometry[1].time <= s->setup_.start_time) odometry.erase(odometry.begin());
  s->started_ = true;
  if (s->audio_source_) s->reader_ = std::thread([raw = s.get()] { raw->ReadStream(); });
  return s;
}

RosStreamSource::~RosStreamSource() {
  stop_.store(true);
  if (reader_.joinable()) reader_.join();
}

RosStreamStats RosStreamSource::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

void RosStreamSource::ReadStream() {
  BagMessage m;
  Status status;
  for (;;) {
    auto more = ReadMessage(m);  // the record buffer is this thread's alone now
    if (!more.ok()) status = more.status();
    if (!more.ok() || !*more) break;
    std::lock_guard<std::mutex> lock(mutex_);
    status = Take(m);
    if (!status.ok()) break;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  stream_ended_ = true;
  stream_error_ = status;
}

Result<bool> RosStreamSource::ReadExact(uint8_t* out, size_t n) {
  const int fd = fileno(options_.input);
  size_t done = 0;
  while (done < n) {
    pollfd p{fd, POLLIN, 0};
    const int ready = ::poll(&p, 1, 100);  // a tenth of a second: a stop is heard that fast
    if (stop_.load()) return Status::Error(options_.label + ": stopped");
    if (options_.stop && options_.stop->load()) return false;  // as if the stream had ended here
    if (ready < 0 && errno == EINTR) continue;
    if (ready <= 0) continue;
    const ssize_t got = ::read(fd, out + done, n - done);
    if (got < 0 && errno == EINTR) continue;
    if (got < 0) return Status::Error(options_.label + ": " + std::strerror(errno));
    if (got == 0) {
      if (done == 0) return false;
      return Status::Error(options_.label + ": the stream ends inside a record");
    }
    done += static_cast<size_t>(got);
  }
  return true;
}

bool RosStreamSource::SetupKnown() const {
  return (format_.has_value() || options_.open_audio) && layouts_.size() == options_.scan_topics.size();
}

std::string RosStreamSource::Missing() const {
  std::string missing;
  auto add = [&](const std::string& what) { missing += (missing.empty() ? "" : ", ") + what; };
  for (const auto& t : options_.scan_topics) {
    if (layouts_.count(t)) continue;
    const auto& first = first_scan_.at(t);
    if (!first || !second_stamp_.count(t))
      add("two scans on " + t);
    else
      add("the mount of " + t + "'s frame (" + FrameId(options_.base_frame) + " -> " + first->frame + " on /tf_static)");
  }
  if (!options_.open_audio && !format_) add("the audio's format on " + options_.audio_info_topic);
  if (!options_.open_audio && audio_.empty()) add("audio on " + options_.audio_topic);
  return missing;
}

Result<bool> RosStreamSource::ReadMessage(BagMessage& message) {
  for (;;) {
    uint8_t word[4];
    auto got = ReadExact(word, 4);
    if (!got.ok()) return got.status();
    if (!*got) return false;
    auto cut = [&]() -> Result<bool> {
      if (options_.stop && options_.stop->load()) return false;  // stopped inside a record: the end
      return Status::Error(options_.label + ": the stream ends inside a record");
    };
    const uint32_t header_len = LoadU32(word);
    if (header_len > kMaxRecordBytes) return Status::Error(options_.label + ": a record header of " + std::to_string(header_len) + " bytes");
    record_.resize(header_len);
    auto header_read = ReadExact(record_.data(), header_len);
    if (!header_read.ok()) return header_read.status();
    auto length_read = ReadExact(word, 4);
    if (!length_read.ok()) return length_read.status();
    if (!*header_read || !*length_read) return cut();
    const uint32_t data_len = LoadU32(word);
    if (data_len > kMaxRecordBytes) return Status::Error(options_.label + ": a record of " + std::to_string(data_len) + " bytes");
    record_.resize(size_t{header_len} + data_len);
    auto data_read = ReadExact(record_.data() + header_len, data_len);
    if (!data_read.ok()) return data_read.status();
    if (!*data_read && data_len > 0) return cut();
    const std::span<const uint8_t> data(record_.data() + header_len, data_len);
    RecordHeader header;
    const bool parsed = ParseRecordHeader(std::span(record_.data(), header_len), header);
    const auto op = header.Get("op");
    const auto id = header.Number("conn", 4);
    if (!parsed || !op || op->size() != 1 || !id) return Status::Error(options_.label + ": a record without op and conn");
    if ((*op)[0] == 0x07) {
      BagConnection c;
      if (!ParseConnection(static_cast<uint32_t>(*id), data, c))
        return Status::Error(options_.label + ": a connection record without topic, type and message_definition");
      const bool wanted = IsTfType(c.type) || first_scan_.count(c.topic) || c.topic == options_.odom_topic ||
                          c.topic == options_.audio_topic || c.topic == options_.audio_info_topic;
      if (wanted) SONOMAP_RETURN_IF_ERROR(decoder_.Add(c).WithContext(options_.label));
      connections_[c.id] = std::move(c);
      continue;
    }
    const auto time = header.TimeNs("time");
    if ((*op)[0] != 0x02 || !time)
      return Status::Error(options_.label + ": a record that is neither a connection nor a message (op " +
                           std::to_string(static_cast<int>((*op)[0])) + ")");
    auto c = connections_.find(static_cast<uint32_t>(*id));
    if (c == connections_.end())
      return Status::Error(options_.label + ": a message of connection " + std::to_string(*id) + " before its connection record");
    message.connection = &c->second;
    message.receipt_ns = *time;
    message.data = data;
    return true;
  }
}

Status RosStreamSource::Take(const BagMessage& m) {
  const BagConnection& c = *m.connection;
  ++stats_.messages;
  if (!decoder_.Has(c.id)) return OkStatus();
  std::string where;
  auto v = decoder_.Decode(m, where);
  // A message that does not decode is its publisher's fault, not the run's: logged, dropped.
  if (!v.ok()) {
    ++stats_.dropped;
    Log(options_.label + ": " + v.message() + "; dropped");
    return OkStatus();
  }
  auto stamped_back = [&](int64_t stamp) {
    int64_t& last = last_stamp_[c.topic];
    if (stamp <= last) {
      ++stats_.dropped;
      if (stats_.dropped <= 10)
        Log(options_.label + ": " + where + ": stamped " + StampText(stamp) + ", not after the previous message's " +
            StampText(last) + "; dropped");
      return true;
    }
    last = stamp;
    return false;
  };
  const std::string odom_frame = FrameId(options_.odom_frame), base_frame = FrameId(options_.base_frame);
  auto early_odometry = [&] {
    if (!started_ && pending_.odometry.size() > kMaxEarlyOdometry) pending_.odometry.erase(pending_.odometry.begin());
  };
  if (IsTfType(c.type)) {
    auto transforms = ReadTransforms(*v, where);
    if (!transforms.ok()) return OkStatus();
    for (const auto& t : *transforms) {
      if (t.parent == odom_frame && t.child == base_frame) {
        if (!options_.odom_topic.empty() || c.topic != "/tf" || stamped_back(t.stamp_ns)) continue;
        pending_.odometry.push_back({FromUnixNanos(t.stamp_ns), PlanarPose(t.child_to_parent)});
        ++stats_.odometry;
        last_sensor_ns_ = std::max(last_sensor_ns_, t.stamp_ns);
        early_odometry();
      } else {
        mounts_.Add(t, c.topic == "/tf_static");
      }
    }
  } else if (c.topic == options_.odom_topic) {
    auto pose = ReadOdometry(*v, where);
    if (!pose.ok() || stamped_back(pose->stamp_ns)) return OkStatus();
    pending_.odometry.push_back({FromUnixNanos(pose->stamp_ns), pose->pose});
    ++stats_.odometry;
    last_sensor_ns_ = std::max(last_sensor_ns_, pose->stamp_ns);
    early_odometry();
  } else if (first_scan_.count(c.topic)) {
    auto scan = ReadScan(*v, where);
    if (!scan.ok()) {
      ++stats_.dropped;
      Log(options_.label + ": " + scan.message() + "; dropped");
      return OkStatus();
    }
    if (stamped_back(scan->stamp_ns)) return OkStatus();
    auto layout = layouts_.find(c.topic);
    if (layout == layouts_.end()) {
      if (!first_scan_[c.topic]) {
        first_scan_[c.topic] = *scan;
        first_scan_[c.topic]->ranges = nullptr;
      } else if (!second_stamp_.count(c.topic)) {
        second_stamp_[c.topic] = scan->stamp_ns;  // the laser's rate
      }
      return OkStatus();
    }
    if (Status same = CheckSameLayout(layout->second.first, *scan, where); !same.ok()) {
      ++stats_.dropped;
      Log(options_.label + ": " + same.message() + "; dropped");
      return OkStatus();
    }
    if (!started_) return OkStatus();  // before the first sample: no frame needs it
    ToRanges(layout->second, *scan, ranges_);
    pending_.sweeps.push_back({laser_index_.at(c.topic), FromUnixNanos(scan->stamp_ns), ranges_});
    ++stats_.sweeps;
    last_sensor_ns_ = std::max(last_sensor_ns_, scan->stamp_ns);
  } else if (c.topic == options_.audio_info_topic) {
    auto info = ReadAudioInfo(*v, where);
    if (!info.ok()) return info.status().WithContext(options_.label);
    if (!audio_info_) {
      audio_info_ = *info;
      audio_info_where_ = where;
      auto format = ChooseAudioFormat(audio_info_, where, options_.audio_format, options_.array_file.device_channels,
                                      options_.array_file.array.sample_rate_hz, options_.audio_topic);
      if (!format.ok()) return format.status().WithContext(options_.label);
      format_ = *format;
      for (const auto& early : unread_audio_)
        SONOMAP_RETURN_IF_ERROR(TakeAudio({early.stamp_ns, early.stamped, early.data}, early.where));
      unread_audio_.clear();
    } else if (!info->SameFormat(*audio_info_)) {
      return Status::Error(options_.label + ": " + where + ": the audio's format changed since " + audio_info_where_);
    }
  } else if (c.topic == options_.audio_topic) {
    auto audio = ReadAudio(*v, c.type, m.receipt_ns, where);
    if (!audio.ok()) return audio.status().WithContext(options_.label);
    if (stamped_back(audio->stamp_ns)) return OkStatus();
    if (!format_) {  // kept as it came until its format is known
      unread_audio_.push_back({audio->stamp_ns, audio->stamped, std::vector<uint8_t>(audio->data.begin(), audio->data.end()), where});
      if (unread_audio_.size() > 1000) unread_audio_.pop_front();
      return OkStatus();
    }
    SONOMAP_RETURN_IF_ERROR(TakeAudio(*audio, where));
  }
  // A laser is mounted once two scans (its rate) and its frame's transform are in.
  for (auto& [topic, first] : first_scan_) {
    if (!first || layouts_.count(topic) || !second_stamp_.count(topic)) continue;
    auto mount = mounts_.Mount(options_.base_frame, first->frame);
    if (!mount.ok()) continue;
    std::string name = LaserName(topic);
    for (const auto& [other, l] : layouts_)
      if (l.mounting.name == name) name += "_" + std::to_string(layouts_.size());
    auto layout = MountLaser(name, *first, *mount, "topic " + topic);
    if (!layout.ok()) return layout.status().WithContext(options_.label);
    layout->mounting.rate_hz = 1e9 / static_cast<double>(second_stamp_.at(topic) - first->stamp_ns);
    if (Status v = layout->mounting.Validate("topic " + topic + ": "); !v.ok()) return std::move(v).WithContext(options_.label);
    layouts_.emplace(topic, std::move(layout).value());
  }
  return OkStatus();
}

Status RosStreamSource::TakeAudio(const RosAudio& audio, const std::string& where) {
  const size_t frame_bytes = format_->bytes * static_cast<size_t>(options_.array_file.device_channels);
  if (audio.data.size() % frame_bytes != 0)
    return Status::Error(options_.label + ": " + where + ": " + std::to_string(audio.data.size()) +
                         " bytes is not a whole number of " + std::to_string(options_.array_file.device_channels) + "-channel " +
                         format_->name + " frames: another channel count than the array file's?");
  AudioBlock block;
  block.stamp_ns = audio.stamp_ns;
  block.stamped = audio.stamped;
  ToPascals(*format_, audio.data, options_.array_file.device_channels, options_.array_file.channel_map, options_.array_file.array.channels(),
            options_.array_file.full_scale_pa, block.pascals);
  if (block.pascals.empty()) return OkStatus();
  ++stats_.audio_messages;
  audio_.push_back(std::move(block));
  if (!started_) {
    const double fs = options_.array_file.array.sample_rate_hz;
    double queued = 0;
    for (const auto& b : audio_) queued += static_cast<double>(b.pascals.size() / options_.array_file.array.channels()) / fs;
    while (queued > kMaxQueuedAudioS && audio_.size() > 1) {
      queued -= static_cast<double>(audio_.front().pascals.size() / options_.array_file.array.channels()) / fs;
      audio_.pop_front();
    }
  }
  return OkStatus();
}

Result<bool> RosStreamSource::Next(seams::SensorChunk& chunk) {
  if (audio_source_) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (stream_ended_ && !stream_error_.ok()) return stream_error_;
    }
    auto more = audio_source_->Next(chunk);
    if (!more.ok() || !*more) return more;
    std::lock_guard<std::mutex> lock(mutex_);
    // The stream ended and the audio has passed its last sensor time:
    // nothing more to pair with, the run ends.
    if (stream_ended_ && ToUnixNanos(chunk.start) > last_sensor_ns_) return false;
    for (auto& p : pending_.odometry) chunk.odometry.push_back(std::move(p));
    for (auto& s : pending_.sweeps) chunk.sweeps.push_back(std::move(s));
    pending_.Clear();
    return true;
  }
  const size_t q = options_.array_file.array.channels();
  const double fs = options_.array_file.array.sample_rate_hz;
  const auto chunk_samples = static_cast<size_t>(std::max(1.0, std::round(0.01 * fs)));
  BagMessage m;
  while (audio_.empty()) {
    auto more = ReadMessage(m);
    if (!more.ok()) return more.status();
    if (!*more) return false;
    SONOMAP_RETURN_IF_ERROR(Take(m));
  }
  AudioBlock& block = audio_.front();
  const size_t frames = block.pascals.size() / q;
  if (block.stamp_ns != 0) {  // its first chunk: the stamp times it
    const Time stamp = FromUnixNanos(block.stamp_ns);
    if (delivered_ == 0) {
      clock_.Restart(0, stamp);
    } else {
      // One message lost is a whole message late: half of one, and the stamps' jitter, is the bound.
      const double late_s = ToSeconds(stamp - clock_.TimeOf(delivered_));
      if (late_s > 0.5 * static_cast<double>(frames) / fs + (block.stamped ? 0.002 : 0.1)) {
        ++stats_.gaps;
        stats_.lost_s += late_s;
        char line[160];
        std::snprintf(line, sizeof line, "%s: %.3f s of audio lost on %s at %.1f s; the frames skip it", options_.label.c_str(),
                      late_s, options_.audio_topic.c_str(), ToSeconds(stamp - setup_.start_time));
        Log(line);
        clock_.Restart(delivered_, stamp);
        gap_ = true;
      } else {
        clock_.Observe(delivered_, stamp);
      }
    }
    stats_.drift_ppm = clock_.drift_ppm();
    block.stamp_ns = 0;
  }
  const size_t n = std::min(chunk_samples, frames);
  chunk = std::move(pending_);
  pending_.Clear();
  chunk.start = clock_.TimeOf(delivered_);
  chunk.gap_before = gap_;
  gap_ = false;
  chunk.samples = n;
  chunk.audio.assign(block.pascals.begin(), block.pascals.begin() + static_cast<std::ptrdiff_t>(n * q));
  block.pascals.erase(block.pascals.begin(), block.pascals.begin() + static_cast<std::ptrdiff_t>(n * q));
  if (block.pascals.empty()) audio_.pop_front();
  delivered_ += n;
  return true;
}

}  // namespace sonomap::bag
