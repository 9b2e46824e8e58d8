#pragma once
// A multichannel capture device, as the live source reads it: interleaved
// float samples at full scale +-1, with the device's own timestamps. The
// ALSA implementation is alsa_device.h; the live source takes any, so that
// what it does on overruns and on a device that goes and comes back is
// testable without a sound card that can be made to fail.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "common/status.h"
#include "common/time.h"

namespace sonomap::capture {

struct CaptureRead {
  size_t frames = 0;  // samples per channel written
  // The device lost samples before these (an overrun: it was not read in
  // time, and ALSA restarted it).
  bool overrun = false;
  // The device had captured `captured` samples (this read's included,
  // counted since it was opened) at system time `at`: none when the device
  // cannot say.
  std::optional<uint64_t> captured;
  Time at;
};

class CaptureDevice {
 public:
  virtual ~CaptureDevice() = default;
  // Blocks until `frames` samples per channel are read into `interleaved`
  // (frames x channels), or fewer after an overrun. An error means the device
  // is gone (unplugged, its driver reset) and must be opened again.
  virtual Result<CaptureRead> Read(float* interleaved, size_t frames) = 0;
};

// Opens the named device for `channels` at `rate_hz`. The error names the
// device and, when it exists but does not fit, what it offers.
using CaptureOpener = std::function<Result<std::unique_ptr<CaptureDevice>>()>;

}  // namespace sonomap::capture
