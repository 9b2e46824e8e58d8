#include "robot_agent/capture/array_file.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/json_reader.h"
#include "sensor/processing_options.h"

namespace sonomap::capture {

Result<ArrayFile> LoadArrayFile(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) return Status::Error(path + ": a folder; expected an array file (.json)");
  std::ifstream in(path);
  if (!in) return Status::Error(path + ": cannot open");
  std::stringstream text;
  text << in.rdbuf();
  auto parsed = ParseJson(text.str());
  if (!parsed.ok()) return parsed.status().WithContext(path);
  JsonReader r;
  ArrayFile file;
  const auto* o = r.ObjectAt(&*parsed, "", {"format", "name", "description", "fs", "full_scale_pa", "microphones", "channels", "processing", "device_channels", "channel_map"});
  if (!r.error()) {
    const std::string format = r.String(o, "", "format");
    if (!r.error() && format != kArrayFormat)
      r.Fail("format", std::string("expected \"") + kArrayFormat + "\", got \"" + format + "\"");
  }
  file.name = r.String(o, "", "name", "");
  file.description = r.String(o, "", "description", "");
  file.channels = r.String(o, "", "channels", "");
  file.array.sample_rate_hz = r.Number(o, "", "fs");
  r.Check(file.array.sample_rate_hz >= 1000 && file.array.sample_rate_hz <= 384000, "fs",
          "a sampling rate in [1000, 384000] Hz", file.array.sample_rate_hz);
  file.full_scale_pa = r.Number(o, "", "full_scale_pa");
  r.Check(file.full_scale_pa > 0 && file.full_scale_pa < 1e6, "full_scale_pa",
          "the sound pressure of a full-scale sample, in (0, 1e6) Pa", file.full_scale_pa);
  if (const auto* mics = r.Field(o, "", "microphones", true)) sensor::ReadMicrophones(r, mics, "microphones", file.array);
  if (!r.error()) r.Fail(file.array.Validate());
  const size_t mics = file.array.channels();
  file.device_channels = static_cast<int>(
      r.Integer(o, "", "device_channels", static_cast<long long>(mics), static_cast<long long>(mics), 1024));
  if (const auto* map = r.ArrayAt(r.Field(o, "", "channel_map", false), "channel_map")) {
    if (!r.error() && map->size() != mics)
      r.Fail("channel_map", "expected one channel per microphone (" + std::to_string(mics) + "), got " +
                                std::to_string(map->size()));
    std::vector<bool> used(static_cast<size_t>(std::max(0, file.device_channels)), false);
    for (size_t i = 0; i < map->size() && !r.error(); ++i) {
      const auto c = r.Integer((*map)[i], JsonReader::Index("channel_map", i), 0, file.device_channels - 1);
      if (r.error()) break;
      if (used[static_cast<size_t>(c)])
        r.Fail(JsonReader::Index("channel_map", i), "channel " + std::to_string(c) + " is already another microphone's");
      used[static_cast<size_t>(c)] = true;
      file.channel_map.push_back(static_cast<int>(c));
    }
  } else if (!r.error()) {
    if (static_cast<size_t>(file.device_channels) != mics)
      r.Fail("channel_map", "required when device_channels (" + std::to_string(file.device_channels) +
                                ") is not the number of microphones (" + std::to_string(mics) + ")");
    for (size_t i = 0; i < mics; ++i) file.channel_map.push_back(static_cast<int>(i));
  }
  if (!r.error()) file.processing = sensor::ReadProcessingOptions(r, r.Field(o, "", "processing", false), "processing", file.array);
  if (r.error()) return r.status().WithContext(path);
  return file;
}

}  // namespace sonomap::capture
