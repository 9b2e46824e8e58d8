// Fuzz target: the ROS node's stream as `sonomap-agent ros` reads it
// (robot_agent/bag/ros_stream.h): the input is written to a file, opened
// with a two-microphone array and one laser, and read chunk by chunk to its
// end. Errors are expected; a crash, a hang or an out-of-bounds read is not.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

#include "robot_agent/bag/ros_stream.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path =
      (std::filesystem::temp_directory_path() / ("sonomap-fuzz-ros-stream-" + std::to_string(getpid()))).string();
  if (FILE* f = std::fopen(path.c_str(), "wb")) {
    std::fwrite(data, 1, size, f);
    std::fclose(f);
  } else {
    return 0;
  }
  FILE* in = std::fopen(path.c_str(), "rb");
  if (!in) return 0;
  sonomap::bag::RosStreamOptions o;
  o.input = in;
  o.label = "fuzz";
  o.scan_topics = {"/scan"};
  o.odom_topic = "/odom";
  o.audio_topic = "/audio";
  o.audio_info_topic = "/audio_info";
  o.array_file.array.sample_rate_hz = 48000;
  o.array_file.array.microphones = {{0.05, 0, 0}, {-0.05, 0, 0}};
  o.array_file.full_scale_pa = 1;
  o.array_file.device_channels = 2;
  o.map = sonomap::OccupancyGrid(20, 20, 0.1, {-1, -1}, sonomap::Cell::kFree);
  o.log = [](const std::string&) {};
  auto source = sonomap::bag::RosStreamSource::Open(o);
  if (source.ok()) {
    sonomap::seams::SensorChunk chunk;
    for (int i = 0; i < 100000; ++i) {
      auto more = (*source)->Next(chunk);
      if (!more.ok() || !*more) break;
    }
  }
  std::fclose(in);
  return 0;
}
