#include "robot_agent/capture/alsa_device.h"

#include <alsa/asoundlib.h>

#include <cerrno>
#include <cstring>
#include <vector>

namespace sonomap::capture {
namespace {

std::string AlsaError(int err) { return snd_strerror(err); }

// alsa-lib prints its own diagnostics to stderr ("ALSA lib pcm.c:2666:...");
// every error here is returned with the device's name instead.
extern "C" void QuietAlsa(const char*, int, const char*, int, const char*, ...) {}

class AlsaDevice : public CaptureDevice {
 public:
  AlsaDevice(snd_pcm_t* pcm, std::string name, int channels, snd_pcm_format_t format)
      : pcm_(pcm), name_(std::move(name)), channels_(channels), format_(format) {}
  ~AlsaDevice() override { snd_pcm_close(pcm_); }

  Result<CaptureRead> Read(float* interleaved, size_t frames) override {
    CaptureRead read;
    if (restarted_) {  // the last read ended at an overrun: these samples follow a gap
      read.overrun = true;
      restarted_ = false;
      captured_ = 0;  // the restarted stream counts again
    }
    const size_t sample_bytes = static_cast<size_t>(snd_pcm_format_physical_width(format_)) / 8;
    if (format_ != SND_PCM_FORMAT_FLOAT_LE) raw_.resize(frames * static_cast<size_t>(channels_) * sample_bytes);
    void* target = format_ == SND_PCM_FORMAT_FLOAT_LE ? static_cast<void*>(interleaved) : raw_.data();
    size_t done = 0;
    bool stamped = true;
    while (done < frames) {
      char* at = static_cast<char*>(target) + done * static_cast<size_t>(channels_) * sample_bytes;
      const snd_pcm_sframes_t got = snd_pcm_readi(pcm_, at, frames - done);
      if (got >= 0) {
        done += static_cast<size_t>(got);
        continue;
      }
      int err = static_cast<int>(got);
      if (err == -EINTR || err == -EAGAIN) continue;
      if (err == -ESTRPIPE) {  // suspended (the machine slept): resume, else restart
        while ((err = snd_pcm_resume(pcm_)) == -EAGAIN) snd_pcm_wait(pcm_, 100);
        if (err == 0) continue;
        err = -EPIPE;
      }
      if (err != -EPIPE) return Gone("reading", err);
      // Overrun: the buffer filled before it was read. The samples read so
      // far are contiguous; those after the restart are not.
      if (const int r = snd_pcm_prepare(pcm_); r < 0) return Gone("recovering from an overrun", r);
      if (const int r = snd_pcm_start(pcm_); r < 0 && r != -EBADFD) return Gone("restarting after an overrun", r);
      if (done > 0) {
        restarted_ = true;
        stamped = false;  // the stream's count is the new one's
        break;
      }
      read.overrun = true;
      captured_ = 0;
    }
    read.frames = done;
    captured_ += done;
    snd_pcm_uframes_t avail = 0;
    snd_htimestamp_t stamp{};
    if (stamped && snd_pcm_htimestamp(pcm_, &avail, &stamp) == 0 && (stamp.tv_sec != 0 || stamp.tv_nsec != 0)) {
      read.captured = captured_ + avail;
      read.at = FromUnixNanos(static_cast<int64_t>(stamp.tv_sec) * 1000000000 + stamp.tv_nsec);
    }
    if (format_ != SND_PCM_FORMAT_FLOAT_LE) Convert(interleaved, done * static_cast<size_t>(channels_));
    return read;
  }

 private:
  Status Gone(const char* what, int err) const {
    return Status::Error("alsa: " + name_ + ": " + what + ": " + AlsaError(err));
  }
  void Convert(float* out, size_t samples) const {
    if (format_ == SND_PCM_FORMAT_S32_LE) {
      const auto* in = reinterpret_cast<const int32_t*>(raw_.data());
      for (size_t i = 0; i < samples; ++i) out[i] = static_cast<float>(static_cast<double>(in[i]) / 2147483648.0);
    } else {
      const auto* in = reinterpret_cast<const int16_t*>(raw_.data());
      for (size_t i = 0; i < samples; ++i) out[i] = static_cast<float>(in[i]) / 32768.0f;
    }
  }

  snd_pcm_t* pcm_;
  std::string name_;
  int channels_;
  snd_pcm_format_t format_;
  uint64_t captured_ = 0;  // samples read since the stream (re)started
  bool restarted_ = false;
  std::vector<char> raw_;
};

}  // namespace

Result<std::unique_ptr<CaptureDevice>> OpenAlsaCapture(const std::string& device, int channels, int rate_hz) {
  const std::string where = "alsa: " + device + ": ";
  snd_lib_error_set_handler(QuietAlsa);
  snd_pcm_t* pcm = nullptr;
  if (const int err = snd_pcm_open(&pcm, device.c_str(), SND_PCM_STREAM_CAPTURE, 0); err < 0)
    return Status::Error(where + "cannot open it for capture: " + AlsaError(err));
  const auto fail = [&](const std::string& message) {
    snd_pcm_close(pcm);
    return Status::Error(where + message);
  };
  snd_pcm_hw_params_t* hw;
  snd_pcm_hw_params_alloca(&hw);
  snd_pcm_hw_params_any(pcm, hw);
  if (snd_pcm_hw_params_set_access(pcm, hw, SND_PCM_ACCESS_RW_INTERLEAVED) < 0)
    return fail("it offers no interleaved access");
  snd_pcm_hw_params_set_rate_resample(pcm, hw, 0);
  unsigned cmin = 0, cmax = 0, rmin = 0, rmax = 0;
  snd_pcm_hw_params_get_channels_min(hw, &cmin);
  snd_pcm_hw_params_get_channels_max(hw, &cmax);
  int rmin_dir = 0, rmax_dir = 0;  // an open bound: the rate is just above (below) it
  snd_pcm_hw_params_get_rate_min(hw, &rmin, &rmin_dir);
  snd_pcm_hw_params_get_rate_max(hw, &rmax, &rmax_dir);
  if (rmin_dir > 0) ++rmin;
  if (rmax_dir < 0 && rmax > rmin) --rmax;
  if (snd_pcm_hw_params_test_channels(pcm, hw, static_cast<unsigned>(channels)) < 0)
    return fail("the array file asks for " + std::to_string(channels) + " channels, and the device offers " +
                (cmin == cmax ? std::to_string(cmin) : std::to_string(cmin) + " to " + std::to_string(cmax)) +
                " channels (is --array the right file, or the device the array's?)");
  snd_pcm_hw_params_set_channels(pcm, hw, static_cast<unsigned>(channels));
  if (snd_pcm_hw_params_test_rate(pcm, hw, static_cast<unsigned>(rate_hz), 0) < 0)
    return fail("the array is sampled at " + std::to_string(rate_hz) + " Hz, and the device offers " +
                (rmin == rmax ? std::to_string(rmin) : std::to_string(rmin) + " to " + std::to_string(rmax)) +
                " Hz without resampling");
  snd_pcm_hw_params_set_rate(pcm, hw, static_cast<unsigned>(rate_hz), 0);
  snd_pcm_format_t format = SND_PCM_FORMAT_UNKNOWN;
  for (const snd_pcm_format_t f : {SND_PCM_FORMAT_FLOAT_LE, SND_PCM_FORMAT_S32_LE, SND_PCM_FORMAT_S16_LE})
    if (snd_pcm_hw_params_test_format(pcm, hw, f) == 0) {
      format = f;
      break;
    }
  if (format == SND_PCM_FORMAT_UNKNOWN) return fail("it offers none of float32, s32 and s16 little-endian samples");
  snd_pcm_hw_params_set_format(pcm, hw, format);
  // 10 ms periods in a 0.5 s buffer: the agent may stall for half a second
  // (a busy CPU, a slow disk) before samples are lost.
  snd_pcm_uframes_t period = static_cast<snd_pcm_uframes_t>(rate_hz / 100);
  snd_pcm_uframes_t buffer = static_cast<snd_pcm_uframes_t>(rate_hz / 2);
  snd_pcm_hw_params_set_period_size_near(pcm, hw, &period, nullptr);
  snd_pcm_hw_params_set_buffer_size_near(pcm, hw, &buffer);
  if (const int err = snd_pcm_hw_params(pcm, hw); err < 0) return fail("setting its parameters: " + AlsaError(err));

  snd_pcm_sw_params_t* sw;
  snd_pcm_sw_params_alloca(&sw);
  snd_pcm_sw_params_current(pcm, sw);
  snd_pcm_sw_params_set_tstamp_mode(pcm, sw, SND_PCM_TSTAMP_ENABLE);
  snd_pcm_sw_params_set_tstamp_type(pcm, sw, SND_PCM_TSTAMP_TYPE_GETTIMEOFDAY);
  snd_pcm_sw_params(pcm, sw);  // without timestamps the samples are timed by their count
  if (const int err = snd_pcm_prepare(pcm); err < 0) return fail("preparing it: " + AlsaError(err));
  if (const int err = snd_pcm_start(pcm); err < 0) return fail("starting it: " + AlsaError(err));
  return std::unique_ptr<CaptureDevice>(new AlsaDevice(pcm, device, channels, format));
}

}  // namespace sonomap::capture
