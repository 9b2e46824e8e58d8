#include "robot_agent/doa/doa_options.h"

#include <cmath>
#include <sstream>

namespace sonomap::doa {

const char* MethodName(Method m) {
  switch (m) {
    case Method::kSrp: return "srp";
    case Method::kSrpPhat: return "srp_phat";
    case Method::kMusic: return "music";
  }
  return "?";
}

Result<Method> ParseMethod(const std::string& name) {
  if (name == "srp") return Method::kSrp;
  if (name == "srp_phat") return Method::kSrpPhat;
  if (name == "music") return Method::kMusic;
  return Status::Error("method: expected srp, srp_phat or music, got \"" + name + "\"");
}

int DoaOptions::window_samples() const { return static_cast<int>(std::lround(window_s * fs)); }
int DoaOptions::hop_samples() const { return static_cast<int>(std::lround(hop_s * fs)); }
int DoaOptions::bin_min() const {
  return std::max(1, static_cast<int>(std::ceil(band_min_hz * window_samples() / fs - 1e-9)));
}
int DoaOptions::bin_max() const {
  return std::min(window_samples() / 2 - 1, static_cast<int>(std::floor(band_max_hz * window_samples() / fs + 1e-9)));
}

Status DoaOptions::Validate() const {
  const auto bad = [](const std::string& field, const std::string& what, double value) {
    std::ostringstream s;
    s << field << ": expected " << what << ", got " << value;
    return Status::Error(s.str());
  };
  if (!(fs > 0)) return bad("fs", "a positive sampling rate", fs);
  if (mics.size() < 2) return bad("microphones", "at least 2", static_cast<double>(mics.size()));
  if (!(window_s > 0) || window_samples() < 16) return bad("window_s", "a window of at least 16 samples", window_s);
  if (!(hop_s > 0) || hop_samples() < 1 || hop_s > window_s) return bad("hop_s", "a hop in (0, window_s]", hop_s);
  if (frames_per_scan < 1) return bad("frames_per_scan", "an integer >= 1", frames_per_scan);
  if (!(band_min_hz >= 0) || !(band_max_hz > band_min_hz)) return bad("band_hz", "0 <= min < max", band_min_hz);
  if (band_max_hz > fs / 2) return bad("band_hz[1]", "at most fs/2", band_max_hz);
  if (bins() < 1) return bad("band_hz", "a band containing at least one STFT bin", band_max_hz - band_min_hz);
  if (azimuths < 4) return bad("azimuths", "an integer >= 4", azimuths);
  if (music_sources < 0 || music_sources >= static_cast<int>(mics.size()))
    return bad("music_sources", "0 (estimate) or an integer in [1, mics - 1]", music_sources);
  if (!(speed_of_sound > 0)) return bad("speed_of_sound", "a positive speed", speed_of_sound);
  return OkStatus();
}

}  // namespace sonomap::doa
