#pragma once
// An ALSA capture PCM (alsa-lib) as a CaptureDevice: interleaved access,
// exactly the array's channel count and rate (no resampling: a resampled
// stream's timing is not the microphones'), 32-bit float, else 32- or 16-bit
// integers converted to float; a 0.5 s buffer read in 10 ms periods; system
// timestamps (CLOCK_REALTIME) of the hardware pointer for the sample clock.

#include <memory>
#include <string>

#include "robot_agent/capture/capture_device.h"

namespace sonomap::capture {

// `device`: an ALSA PCM name ("hw:1,0", "plughw:CARD=UMA16", "default", a
// name defined in an asoundrc).
Result<std::unique_ptr<CaptureDevice>> OpenAlsaCapture(const std::string& device, int channels, int rate_hz);

}  // namespace sonomap::capture
