#pragma once
// What one DoA pipeline runs: one method of the processing options
// (sensor/processing_options.h, the one place they are described and
// validated) over one microphone array. Nothing here restates a parameter;
// the accessors derive the sample counts and bins the math needs.
//
// Frames: microphone positions and azimuths are in the robot frame (x
// forward, y left); azimuth 0 = +x, counter-clockwise, radians unless _deg.

#include <Eigen/Core>
#include <vector>

#include "common/status.h"
#include "sensor/array_geometry.h"
#include "sensor/processing_options.h"

namespace sonomap::doa {

using Method = sensor::DoaMethod;
using sensor::MethodName;
using sensor::ParseMethod;

struct DoaOptions {
  Method method = Method::kSrp;
  sensor::ProcessingOptions processing;
  sensor::ArrayGeometry array;

  int window_samples() const { return processing.WindowSamples(array.sample_rate_hz); }
  int hop_samples() const { return processing.HopSamples(array.sample_rate_hz); }
  // First and last STFT bin (inclusive) inside the band.
  int bin_min() const { return processing.BinMin(array.sample_rate_hz); }
  int bin_max() const { return processing.BinMax(array.sample_rate_hz); }
  int bins() const { return processing.Bins(array.sample_rate_hz); }
  Status Validate() const {
    SONOMAP_RETURN_IF_ERROR(array.Validate());
    return processing.Validate(array);
  }
};

}  // namespace sonomap::doa
