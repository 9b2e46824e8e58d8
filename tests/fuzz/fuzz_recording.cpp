// Fuzz target: the recording reader (robot_agent/io/recording.h). A real
// recording of 0.1 s is made once, from a shipped scenario; each input then
// replaces one of its text files (the first byte picks which: meta.json,
// odometry.csv, ground_truth.csv, laser_front.csv, map.yaml) and the folder
// is opened and read to its end. Errors are expected; a crash, a hang or an
// out-of-bounds read is not.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "robot_agent/io/recording.h"
#include "robot_agent/sim/simulated_source.h"

namespace {

namespace fs = std::filesystem;
const char* const kFiles[] = {"meta.json", "odometry.csv", "ground_truth.csv", "laser_front.csv", "map.yaml"};

// The recording every input starts from, and a folder of links to it.
const fs::path& Original() {
  static const fs::path dir = [] {
    const fs::path base = fs::temp_directory_path() / ("sonomap-fuzz-recording-" + std::to_string(getpid()));
    fs::remove_all(base);
    fs::create_directories(base);
    sonomap::sim::SimulatorOptions options;
    options.duration_s = 0.1;
    auto source = sonomap::sim::OpenSimulation(SONOMAP_SOURCE_DIR "/robot_agent/scenarios/room-1src.json", options);
    if (!source.ok()) __builtin_trap();
    auto writer = sonomap::io::RecordingWriter::Create((base / "original").string(), (*source)->setup());
    if (!writer.ok()) __builtin_trap();
    sonomap::seams::SensorChunk chunk;
    while (true) {
      auto more = (*source)->Next(chunk);
      if (!more.ok()) __builtin_trap();
      if (!*more) break;
      if (!(*writer)->Write(chunk).ok()) __builtin_trap();
    }
    if (!(*writer)->Close().ok()) __builtin_trap();
    return base;
  }();
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const fs::path& base = Original();
  const fs::path work = base / "work";
  fs::remove_all(work);
  fs::create_directories(work);
  const std::string replaced = kFiles[data[0] % (sizeof kFiles / sizeof *kFiles)];
  for (const auto& entry : fs::directory_iterator(base / "original"))
    if (entry.path().filename() != replaced) fs::create_symlink(entry.path(), work / entry.path().filename());
  std::ofstream(work / replaced, std::ios::binary).write(reinterpret_cast<const char*>(data + 1), static_cast<std::streamsize>(size - 1));
  auto reader = sonomap::io::RecordingReader::Open(work.string());
  if (!reader.ok()) return 0;
  std::vector<float> audio(256 * (*reader)->channels());
  // Every read either gives data, ends, or returns an error: never a crash.
  while (true) {
    auto got = (*reader)->ReadAudio(audio.data(), 256);
    if (!got.ok() || *got == 0) break;
  }
  std::vector<float> ranges;
  sonomap::Time time;
  for (size_t laser = 0; laser < (*reader)->setup().lasers.size(); ++laser)
    while (true) {
      auto more = (*reader)->ReadLaser(laser, time, ranges);
      if (!more.ok() || !*more) break;
    }
  return 0;
}
