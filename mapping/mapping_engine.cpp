#include "mapping/mapping_engine.h"

#include <cstdio>

namespace sonomap::mapping {

std::string LevelUnit(const std::optional<LevelBand>& band) {
  std::string unit = "dB SPL re 1 m";
  if (!band || band->max_hz <= 0) return unit;
  // Hz below 1 kHz, else kHz to the tens of Hz that the bins resolve.
  const auto hz = [](double f) {
    char text[32];
    if (f < 1000) std::snprintf(text, sizeof text, "%.0f Hz", f);
    else std::snprintf(text, sizeof text, "%.3g kHz", f / 1000);
    return std::string(text);
  };
  std::string low = hz(band->min_hz), high = hz(band->max_hz);
  // "1-5 kHz" rather than "1 kHz-5 kHz" when both are in one unit.
  const bool kilo = band->min_hz >= 1000;
  if (kilo == (band->max_hz >= 1000)) low = low.substr(0, low.size() - (kilo ? 4 : 3));
  unit += ", " + low + "-" + high;
  if (band->mixed) unit += ", mixed bands";
  return unit;
}

}  // namespace sonomap::mapping
