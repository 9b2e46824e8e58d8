#include "robot_agent/commands/inspect.h"

#include <cmath>
#include <cstdio>

#include "robot_agent/commands/command_common.h"
#include "robot_agent/io/recording.h"
#include "robot_agent/progress.h"

namespace sonomap::agent {

int RunInspect(const CliArgs& args) {
  const auto dir = args.Get("recording");
  if (!dir) return Usage("inspect", "--recording DIR is required (see --help)");
  auto reader = io::RecordingReader::Open(*dir);
  if (!reader.ok()) return Fail("inspect", reader.message());
  auto& r = **reader;
  const auto& setup = r.setup();
  // The audio in full: every sample finite, and as many frames as the header says.
  const size_t q = r.channels();
  const double fs = setup.array.sample_rate_hz;
  std::vector<float> chunk(4096 * q);
  int64_t frames = 0;
  float peak = 0;
  Progress progress("inspect audio", r.duration_s(), args.Has("quiet"));
  while (true) {
    auto read = r.ReadAudio(chunk.data(), 4096);
    if (!read.ok()) return Fail("inspect", *dir + ": " + read.message());
    const size_t got = *read;
    if (got == 0) break;
    for (size_t i = 0; i < got * q; ++i) {
      const float v = chunk[i];
      if (!std::isfinite(v)) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "%s: audio.wav: sample %lld (t = %.6f s), channel %zu is %s", dir->c_str(),
                      static_cast<long long>(frames) + static_cast<long long>(i / q),
                      static_cast<double>(frames + static_cast<int64_t>(i / q)) / fs, i % q, std::isnan(v) ? "NaN" : "infinite");
        return Fail("inspect", buf);
      }
      peak = std::max(peak, std::abs(v));
    }
    frames += static_cast<int64_t>(got);
    progress.Update(static_cast<double>(frames) / fs);
  }
  progress.Finish(static_cast<double>(frames) / fs);
  if (frames != r.audio_frames())
    return Fail("inspect", *dir + ": audio.wav: the header declares " + std::to_string(r.audio_frames()) +
                               " frames, " + std::to_string(frames) + " could be read");
  // At least one scan must fit, or every frame would be empty.
  const auto& p = setup.processing;
  const int64_t scan_samples = p.WindowSamples(fs) + static_cast<int64_t>(p.frames_per_scan - 1) * p.HopSamples(fs);
  if (scan_samples > frames) {
    char buf[200];
    std::snprintf(buf, sizeof buf, "%s: meta.json: processing: one scan needs %.3f s of audio (window_s, hop_s, "
                  "frames_per_scan %d), the recording has %.3f s", dir->c_str(), static_cast<double>(scan_samples) / fs,
                  p.frames_per_scan, static_cast<double>(frames) / fs);
    return Fail("inspect", buf);
  }
  std::printf("%s: valid recording of \"%s\"\n", dir->c_str(), setup.name.c_str());
  std::printf("  audio: %zu channels at %.0f Hz, %.2f s, all samples finite, peak %.3g Pa (%.1f dB SPL)\n", r.channels(),
              fs, r.duration_s(), static_cast<double>(peak), 20 * std::log10(std::max(static_cast<double>(peak), 1e-12) / 20e-6));
  std::printf("  odometry: %zu poses; ground truth: %zu poses\n", r.odometry().size(), r.ground_truth().size());
  for (size_t l = 0; l < setup.lasers.size(); ++l)
    std::printf("  laser %s: %zu sweeps of %d rays\n", setup.lasers[l].name.c_str(), r.laser_scan_count(l),
                setup.lasers[l].rays);
  std::printf("  map: %d x %d cells at %.3f m\n", setup.map.width(), setup.map.height(), setup.map.resolution());
  std::printf("  processing: %s, %d azimuths, band %.0f-%.0f Hz, %.0f ms per scan\n",
              sensor::MethodNames(p.methods).c_str(), p.azimuths, p.band_min_hz, p.band_max_hz,
              1e3 * static_cast<double>(scan_samples) / fs);
  if (!setup.truth_sources.empty())
    std::printf("  truth: the positions of %zu source%s\n", setup.truth_sources.size(), setup.truth_sources.size() == 1 ? "" : "s");
  return 0;
}

}  // namespace sonomap::agent
