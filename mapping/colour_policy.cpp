#include "mapping/colour_policy.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace sonomap::mapping {

ColourRange LayerColourRange(const std::string& unit, const std::vector<float>& values) {
  double high = -std::numeric_limits<double>::infinity();
  for (float v : values)
    if (std::isfinite(v)) high = std::max(high, static_cast<double>(v));
  if (IsDecibelUnit(unit)) {
    const double top = std::isfinite(high) ? std::ceil(high) : 0.0;
    return {top - kLayerRangeDb, top};
  }
  if (unit == "probability") return {0, 1};
  return {0, std::isfinite(high) ? std::max(1.0, high) : 1.0};
}

}  // namespace sonomap::mapping
