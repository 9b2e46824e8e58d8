#pragma once
// The agent's audio processing parameters: the one type for them, read from
// a scenario's or a recording's `processing` block (ReadProcessingOptions),
// from the command line, or from a Hello (FromProto in
// wire/sensor_conversions.h), and validated in one place (Validate).
//
// Frames: azimuths are in the robot frame (x forward, y left), azimuth 0 =
// +x, counter-clockwise, evenly spaced from 0. Units SI unless a name says.

#include <string>
#include <vector>

#include "common/status.h"
#include "sensor/array_geometry.h"

namespace sonomap {
class JsonReader;
}

namespace sonomap::sensor {

enum class DoaMethod { kSrp, kSrpPhat, kMusic };

const char* MethodName(DoaMethod m);  // "srp", "srp_phat", "music"
Result<DoaMethod> ParseMethod(const std::string& name);
// "srp,music": one or more distinct methods, in order.
Result<std::vector<DoaMethod>> ParseMethods(const std::string& list);
std::string MethodNames(const std::vector<DoaMethod>& methods);  // "srp,music"

// Bounds on what allocates (steering tables, scans): stated, checked before use.
inline constexpr int kMaxAzimuths = 36000;
inline constexpr int kMaxFramesPerScan = 1000;

struct ProcessingOptions {
  // One audio scan per method in every frame, in this order. The default:
  // calibrated SRP for the intensity map (paper 1) and MUSIC for the DoA
  // peaks of ray tracing (paper 2).
  std::vector<DoaMethod> methods = {DoaMethod::kSrp, DoaMethod::kMusic};
  double window_s = 0.025;        // STFT window (periodic Hann)
  double hop_s = 0.010;           // STFT hop
  int frames_per_scan = 10;       // L: STFT frames averaged per scan
  double band_min_hz = 1000;
  double band_max_hz = 5000;
  int azimuths = 360;             // steering directions, evenly spaced from 0
  int music_sources = 0;          // MUSIC signal-subspace size; 0 = estimate (MDL)
  double speed_of_sound = 343.0;  // m/s

  int WindowSamples(double fs) const;
  int HopSamples(double fs) const;
  // First and last STFT bin (inclusive) inside the band.
  int BinMin(double fs) const;
  int BinMax(double fs) const;
  int Bins(double fs) const { return BinMax(fs) - BinMin(fs) + 1; }
  bool Has(DoaMethod m) const;

  // Every field and their combinations with the array's rate and size (the
  // array itself is checked by ArrayGeometry::Validate: a one-microphone
  // world can be simulated, but not given to the DoA); the error names the
  // field (after `prefix`, e.g. "processing.") and the value.
  Status Validate(const ArrayGeometry& array, const std::string& prefix = "") const;
};

// Reads a `processing` block (FORMAT.md) at `path` over `defaults`:
//   method    srp | srp_phat | music: the first scan of each frame; the
//             other default methods follow it (so "music" gives music,srp)
//   methods   a list of methods instead (not with `method`)
//   window_s, hop_s, frames_per_scan, band_hz [lo, hi], azimuths,
//   sources   (MUSIC subspace size, null = estimate), speed_of_sound
// A missing block gives `defaults`. Errors go to `reader`; the result is
// validated against `array` when the reader has no error.
ProcessingOptions ReadProcessingOptions(JsonReader& reader, const void* json_value, const std::string& path,
                                        const ArrayGeometry& array, ProcessingOptions defaults = {});

}  // namespace sonomap::sensor
