#include "sensor/processing_options.h"

#include <algorithm>
#include <cmath>

#include "common/json_reader.h"

namespace sonomap::sensor {
namespace {

Status Bad(const std::string& field, const std::string& what, double value) {
  return Status::Error(field + ": expected " + what + ", got " + NumberText(value));
}

}  // namespace

const char* MethodName(DoaMethod m) {
  switch (m) {
    case DoaMethod::kSrp: return "srp";
    case DoaMethod::kSrpPhat: return "srp_phat";
    case DoaMethod::kMusic: return "music";
  }
  return "?";
}

Result<DoaMethod> ParseMethod(const std::string& name) {
  if (name == "srp") return DoaMethod::kSrp;
  if (name == "srp_phat") return DoaMethod::kSrpPhat;
  if (name == "music") return DoaMethod::kMusic;
  return Status::Error("expected srp, srp_phat or music, got \"" + name + "\"");
}

Result<std::vector<DoaMethod>> ParseMethods(const std::string& list) {
  std::vector<DoaMethod> out;
  size_t begin = 0;
  while (true) {
    const size_t comma = list.find(',', begin);
    const std::string name = list.substr(begin, comma == std::string::npos ? std::string::npos : comma - begin);
    auto m = ParseMethod(name);
    if (!m.ok()) return Status::Error("expected a list like srp,music: " + m.message());
    if (std::find(out.begin(), out.end(), *m) != out.end())
      return Status::Error("\"" + name + "\" is listed twice in \"" + list + "\"");
    out.push_back(*m);
    if (comma == std::string::npos) return out;
    begin = comma + 1;
  }
}

std::string MethodNames(const std::vector<DoaMethod>& methods) {
  std::string s;
  for (DoaMethod m : methods) s += (s.empty() ? "" : ",") + std::string(MethodName(m));
  return s;
}

int ProcessingOptions::WindowSamples(double fs) const { return static_cast<int>(std::lround(window_s * fs)); }
int ProcessingOptions::HopSamples(double fs) const { return static_cast<int>(std::lround(hop_s * fs)); }
int ProcessingOptions::BinMin(double fs) const {
  return std::max(1, static_cast<int>(std::ceil(band_min_hz * WindowSamples(fs) / fs - 1e-9)));
}
int ProcessingOptions::BinMax(double fs) const {
  return std::min(WindowSamples(fs) / 2 - 1, static_cast<int>(std::floor(band_max_hz * WindowSamples(fs) / fs + 1e-9)));
}
bool ProcessingOptions::Has(DoaMethod m) const { return std::find(methods.begin(), methods.end(), m) != methods.end(); }

Status ProcessingOptions::Validate(const ArrayGeometry& array, const std::string& prefix) const {
  const double fs = array.sample_rate_hz;
  const auto f = [&](const char* name) { return prefix + name; };
  if (!(fs >= 1000 && fs <= 384000))
    return Bad(f("fs"), "the array's sampling rate in [1000, 384000] Hz", fs);
  if (methods.empty()) return Status::Error(f("methods") + ": expected at least one of srp, srp_phat, music");
  for (size_t i = 0; i < methods.size(); ++i)
    for (size_t j = 0; j < i; ++j)
      if (methods[i] == methods[j])
        return Status::Error(f("methods") + ": \"" + MethodName(methods[i]) + "\" is listed twice");
  // The window is at most 1 s, so no allocation below can be huge.
  if (!(window_s > 0 && window_s <= 1) || WindowSamples(fs) < 16)
    return Bad(f("window_s"), "a window in (0, 1] s of at least 16 samples", window_s);
  if (!(hop_s > 0 && hop_s <= window_s) || HopSamples(fs) < 1) return Bad(f("hop_s"), "a hop in (0, window_s]", hop_s);
  if (frames_per_scan < 1 || frames_per_scan > kMaxFramesPerScan)
    return Bad(f("frames_per_scan"), "an integer in [1, " + std::to_string(kMaxFramesPerScan) + "]", frames_per_scan);
  if (!(band_min_hz >= 0 && band_min_hz < band_max_hz))
    return Bad(f("band_hz[0]"), "0 <= band_hz[0] < band_hz[1]", band_min_hz);
  if (!(band_max_hz <= fs / 2)) return Bad(f("band_hz[1]"), "at most fs/2 = " + NumberText(fs / 2) + " Hz", band_max_hz);
  if (Bins(fs) < 1) return Bad(f("band_hz"), "a band containing at least one STFT bin, width", band_max_hz - band_min_hz);
  if (azimuths < 4 || azimuths > kMaxAzimuths)
    return Bad(f("azimuths"), "an integer in [4, " + std::to_string(kMaxAzimuths) + "]", azimuths);
  if (music_sources < 0 || music_sources >= static_cast<int>(array.channels()))
    return Bad(f("sources"), "0 or null (estimate) or an integer in [1, microphones - 1 = " +
                                 std::to_string(array.channels() - 1) + "]", music_sources);
  if (music_sources > frames_per_scan)
    return Bad(f("sources"), "at most frames_per_scan = " + std::to_string(frames_per_scan) +
                                 " (a scan of L frames spans at most L directions)", music_sources);
  if (!(speed_of_sound >= 100 && speed_of_sound <= 2000))
    return Bad(f("speed_of_sound"), "a speed in [100, 2000] m/s", speed_of_sound);
  return OkStatus();
}

ProcessingOptions ReadProcessingOptions(JsonReader& r, const void* json_value, const std::string& path,
                                        const ArrayGeometry& array, ProcessingOptions p) {
  const auto* value = static_cast<const JsonReader::Value*>(json_value);
  const JsonReader::Object* o = r.ObjectAt(value, path,
      {"method", "methods", "window_s", "hop_s", "frames_per_scan", "band_hz", "azimuths", "sources", "speed_of_sound"});
  if (!o) return p;
  const JsonReader::Value* one = r.Field(o, path, "method", false);
  const JsonReader::Value* list = r.Field(o, path, "methods", false);
  if (one && list) r.Fail(JsonReader::Join(path, "methods"), "give either method or methods, not both");
  if (one) {
    auto m = ParseMethod(r.String(o, path, "method"));
    if (!r.error() && !m.ok()) r.Fail(JsonReader::Join(path, "method"), m.message());
    if (m.ok()) {
      // The named method first, then the other defaults.
      std::vector<DoaMethod> methods = {*m};
      for (DoaMethod d : p.methods)
        if (d != *m) methods.push_back(d);
      p.methods = methods;
    }
  }
  if (const JsonReader::Array* a = r.ArrayAt(list, JsonReader::Join(path, "methods"))) {
    p.methods.clear();
    for (size_t i = 0; i < a->size(); ++i) {
      const std::string at = JsonReader::Index(JsonReader::Join(path, "methods"), i);
      if (!(*a)[i].is_string()) {
        r.Fail(at, "expected a method name, got " + JsonReader::Describe((*a)[i]));
        break;
      }
      auto m = ParseMethod(std::string((*a)[i].as_string()));
      if (!m.ok()) r.Fail(at, m.message());
      else p.methods.push_back(*m);
    }
  }
  p.window_s = r.Number(o, path, "window_s", p.window_s);
  p.hop_s = r.Number(o, path, "hop_s", p.hop_s);
  p.frames_per_scan = static_cast<int>(r.Integer(o, path, "frames_per_scan", p.frames_per_scan, 1, kMaxFramesPerScan));
  if (const JsonReader::Value* band = r.Field(o, path, "band_hz", false)) {
    const auto b = r.Numbers(band, JsonReader::Join(path, "band_hz"), 2);
    p.band_min_hz = b[0];
    p.band_max_hz = b[1];
  }
  p.azimuths = static_cast<int>(r.Integer(o, path, "azimuths", p.azimuths, 4, kMaxAzimuths));
  const JsonReader::Value* k = r.Field(o, path, "sources", false);
  if (k && !k->is_null()) p.music_sources = static_cast<int>(r.Integer(*k, JsonReader::Join(path, "sources"), 1, kMaxMicrophones));
  p.speed_of_sound = r.Number(o, path, "speed_of_sound", p.speed_of_sound);
  if (!r.error())
    r.Fail(p.Validate(array, path.empty() ? "" : path + "."));
  return p;
}

}  // namespace sonomap::sensor
