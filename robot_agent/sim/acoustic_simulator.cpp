#include "robot_agent/sim/acoustic_simulator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

namespace sonomap::sim {

AcousticSimulator::AcousticSimulator(const Scenario& scenario, const World& world, size_t block_samples)
    : scenario_(scenario),
      model_(scenario, world),
      fs_(scenario.robot.array.sample_rate_hz),
      block_samples_(block_samples),
      mics_(scenario.robot.array.microphones) {}

Result<std::unique_ptr<AcousticSimulator>> AcousticSimulator::Create(const Scenario& scenario, const World& world,
                                                                    uint64_t seed, size_t block_samples) {
  // The image model's cost: its memory grows with the images, and each
  // block checks every image's path against every wall segment. Both grow
  // as segments^order, so a detailed floor plan at a high order would never
  // finish (20,000 segments at order 2: 4e8 images). The bounds keep a run
  // under about 100 MB of images and 10 CPU seconds per simulated second.
  const size_t walls = world.acoustic_walls().size();
  const double images = ImageSourceModel::CountUpperBound(scenario, walls);
  const double checks_per_s = images * static_cast<double>(walls) * scenario.robot.array.sample_rate_hz /
                              static_cast<double>(std::max<size_t>(block_samples, 1));
  const auto too_complex = [&](const std::string& what) {
    char buf[320];
    std::snprintf(buf, sizeof buf,
                  "acoustics.reflection_order: %d with %zu wall segments and %zu source%s gives up to %.3g image sources%s; "
                  "use fewer wall segments (one per straight run) or a lower reflection_order",
                  scenario.acoustics.reflection_order, walls, scenario.sources.size(), scenario.sources.size() == 1 ? "" : "s",
                  images, what.c_str());
    return Status::Error(buf);
  };
  if (images > kMaxImageSources)
    return too_complex(" (at most " + std::to_string(static_cast<long long>(kMaxImageSources)) + ")");
  if (checks_per_s > kMaxPathChecksPerSecond) {
    char buf[160];
    std::snprintf(buf, sizeof buf, ", %.3g path checks per simulated second (at most %.3g)", checks_per_s,
                  kMaxPathChecksPerSecond);
    return too_complex(buf);
  }
  std::unique_ptr<AcousticSimulator> sim(new AcousticSimulator(scenario, world, block_samples));
  const double max_delay = sim->model_.max_path_length() / scenario.acoustics.speed_of_sound * sim->fs_;
  if (scenario.acoustics.late_reverberation) {
    const auto room = EstimateRoom(scenario, world);
    if (room && room->mean_absorption() < 1) {
      const size_t taps = LateReverberation::ResponseTaps(*room, sim->fs_, scenario.acoustics.speed_of_sound,
                                                          scenario.acoustics.reflection_order);
      const double bytes = LateReverberation::BytesNeeded(taps, sim->mics_.size());
      if (bytes > kMaxTailBytes) {
        char buf[360];
        std::snprintf(buf, sizeof buf,
                      "acoustics.late_reverberation: the tail of this room (Eyring T60 %.2f s, %zu taps at %.0f Hz) for %zu "
                      "microphones needs %.0f MB (at most %.0f); use fewer microphones, a lower fs, or late_reverberation false",
                      room->Rt60Eyring(), taps, sim->fs_, sim->mics_.size(), bytes / 1e6, kMaxTailBytes / 1e6);
        return Status::Error(buf);
      }
      sim->tail_ = std::make_unique<LateReverberation>(*room, sim->mics_, sim->fs_, scenario.acoustics.speed_of_sound,
                                                       scenario.acoustics.reflection_order, seed);
      for (const Source& source : scenario.sources)
        sim->tail_gain_.push_back(LateReverberation::SourceGain(source.ref_distance, source.directivity));
    }
  }
  // Start the sources before t = 0 by the longest path (or the tail), so
  // the field is already stationary when the recording starts.
  const double lead_in = std::max(max_delay, sim->tail_ ? static_cast<double>(sim->tail_->response_samples()) : 0.0);
  sim->first_sample_ = -static_cast<int64_t>(lead_in) - 4;
  // Seeds: one stream per role, so adding a microphone does not change the sources.
  for (size_t i = 0; i < scenario.sources.size(); ++i) {
    auto signal = SourceSignal::Create(scenario.sources[i].signal, sim->fs_, seed * 1000 + 1 + i, scenario.file_path,
                                       sim->first_sample_);
    if (!signal.ok()) return signal.status().WithContext("sources[" + std::to_string(i) + "]");
    sim->signals_.push_back(std::move(signal).value());
    sim->source_pascal_.push_back(DbSplToPascal(scenario.sources[i].level_db));
  }
  for (size_t m = 0; m < sim->mics_.size(); ++m) {
    sim->background_.emplace_back(scenario.acoustics.background_noise, seed * 1000 + 300 + m);
    sim->self_noise_.emplace_back(NoiseColour::kPink, seed * 1000 + 600 + m);
  }
  sim->background_pascal_ = DbSplToPascal(scenario.acoustics.background_noise_db);
  sim->self_noise_pascal_ = scenario.robot.self_noise_db > 0 ? DbSplToPascal(scenario.robot.self_noise_db) : 0.0;

  // The delay lines hold the longest path plus a block and the interpolator's
  // reach, and the tail's partition the signals run ahead of the output by.
  const size_t ahead = sim->tail_ ? LateReverberation::kPartition : 0;
  size_t size = 1;
  while (size < static_cast<size_t>(max_delay) + 2 * block_samples + ahead + 16) size <<= 1;
  sim->line_mask_ = size - 1;
  sim->lines_.resize(scenario.sources.size());
  for (auto& phases : sim->lines_)
    for (auto& line : phases) line.assign(2 * size, 0.0f);
  sim->history_.assign(scenario.sources.size(), std::vector<float>(kTapsPerPhase - 1, 0.0f));
  sim->DesignUpsampler();
  sim->filled_up_to_ = sim->first_sample_;
  // Prime the upsampler: the signal runs kDelay samples ahead of the lines.
  for (size_t s = 0; s < sim->signals_.size(); ++s) {
    std::vector<float> lead((kTapsPerPhase - 1) / 2);
    sim->signals_[s].Generate(lead.data(), lead.size());
    for (float v : lead) sim->history_[s].push_back(v * static_cast<float>(sim->source_pascal_[s]));
    sim->history_[s].erase(sim->history_[s].begin(), sim->history_[s].begin() + static_cast<long>(lead.size()));
  }
  return sim;
}

namespace {
double BesselI0(double x) {
  double sum = 1, term = 1;
  for (int k = 1; k < 50; ++k) {
    term *= (x / (2 * k)) * (x / (2 * k));
    sum += term;
  }
  return sum;
}
}  // namespace

void AcousticSimulator::DesignUpsampler() {
  // Windowed sinc with its cut-off at 0.46 fs of the base rate, Kaiser beta 8
  // (about 80 dB of stop band): flat to 0.38 fs, stop band from 0.54 fs.
  constexpr int kTaps = kOversample * (kTapsPerPhase - 1) + 1;
  constexpr double kCentre = (kTaps - 1) / 2.0;
  constexpr double kBeta = 8.0;
  const double cutoff = 0.46 / kOversample;  // cycles per upsampled sample
  for (int k = 0; k < kTaps; ++k) {
    const double t = k - kCentre;
    const double sinc = t == 0 ? 2 * cutoff : std::sin(2 * kPi * cutoff * t) / (kPi * t);
    const double w = BesselI0(kBeta * std::sqrt(1 - (t / kCentre) * (t / kCentre))) / BesselI0(kBeta);
    upsampler_[k % kOversample][k / kOversample] = static_cast<float>(kOversample * sinc * w);
  }
  // Normalise each phase to unit DC gain, so a constant stays constant.
  for (auto& phase : upsampler_) {
    double sum = 0;
    for (float h : phase) sum += h;
    for (float& h : phase) h = static_cast<float>(h / sum);
  }
}

void AcousticSimulator::FillSignals(int64_t up_to_sample) {
  if (up_to_sample <= filled_up_to_) return;
  // Output sample i at phase r is sum_j h[4j + r] x[i + D - j], D the filter's
  // delay in base samples, so x must run D samples ahead of the lines.
  const size_t count = static_cast<size_t>(up_to_sample - filled_up_to_);
  std::vector<float> chunk(count);
  if (tail_) tail_input_.assign(count, 0.0f);
  for (size_t s = 0; s < signals_.size(); ++s) {
    signals_[s].Generate(chunk.data(), count);
    const float scale = static_cast<float>(source_pascal_[s]);
    std::vector<float>& x = history_[s];  // x[0] is base sample filled_up_to_ + kDelay - (kTapsPerPhase - 1)
    for (float v : chunk) x.push_back(v * scale);
    if (tail_) {
      // The tail's input is what the source emits at each line sample (the
      // signal runs kDelay samples ahead of the lines): it keeps decaying
      // after a switch-off. Before t = 0 the world is as it is at 0.
      const Source& source = scenario_.sources[s];
      const float gain = static_cast<float>(tail_gain_[s]);
      const float* emitted = x.data() + (kTapsPerPhase - 1) / 2;
      for (size_t i = 0; i < count; ++i) {
        const double t = std::max(0.0, static_cast<double>(filled_up_to_ + static_cast<int64_t>(i)) / fs_);
        if (source.ActiveAt(t)) tail_input_[i] += gain * emitted[i];
      }
    }
    for (size_t i = 0; i < count; ++i) {
      const size_t p = static_cast<size_t>(filled_up_to_ + static_cast<int64_t>(i)) & line_mask_;
      const float* window = x.data() + i;  // kTapsPerPhase samples, oldest first
      for (int r = 0; r < kOversample; ++r) {
        const auto& h = upsampler_[r];
        float acc = 0;
        for (int j = 0; j < kTapsPerPhase; ++j) acc += h[j] * window[kTapsPerPhase - 1 - j];
        lines_[s][r][p] = lines_[s][r][p + line_mask_ + 1] = acc;
      }
    }
    x.erase(x.begin(), x.end() - (kTapsPerPhase - 1));
  }
  if (tail_) tail_->Feed(tail_input_.data(), count);
  filled_up_to_ = up_to_sample;
}

void AcousticSimulator::EvaluatePaths(const Pose2& pose, int64_t at_sample, std::vector<float>& delays,
                                      std::vector<float>& gains) const {
  const auto& images = model_.images();
  const size_t q = mics_.size();
  delays.resize(images.size() * q);
  gains.resize(images.size() * q);
  std::vector<Eigen::Vector3d> world_mics(q);
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (size_t m = 0; m < q; ++m) {
    const Eigen::Vector2d xy = pose * mics_[m].head<2>();
    world_mics[m] = {xy.x(), xy.y(), mics_[m].z()};
    centre += world_mics[m] / static_cast<double>(q);
  }
  const double t = static_cast<double>(at_sample) / fs_;
  const double c = scenario_.acoustics.speed_of_sound;
  for (size_t i = 0; i < images.size(); ++i) {
    const ImageSource& img = images[i];
    const Source& src = scenario_.sources[img.source];
    // Validity at the array centre holds for the whole (small) array.
    const double path_gain =
        src.ActiveAt(t) ? model_.PathGain(img, centre.head<2>(), centre.z()) : 0.0;
    for (size_t m = 0; m < q; ++m) {
      const double r = std::hypot((img.image - world_mics[m].head<2>()).norm(), img.z - world_mics[m].z());
      delays[i * q + m] = static_cast<float>(std::max(r / c * fs_, 2.0));
      gains[i * q + m] = static_cast<float>(path_gain * src.ref_distance / std::max(r, 1e-3));
    }
  }
}

void AcousticSimulator::RenderBlock(const Pose2& start, const Pose2& end, double speed_start,
                                    double speed_end, float* out) {
  const size_t q = mics_.size();
  const size_t n = block_samples_;
  const int64_t n0 = sample_;
  if (!have_start_) {
    EvaluatePaths(start, n0, delays_start_, gains_start_);
    have_start_ = true;
  }
  EvaluatePaths(end, n0 + static_cast<int64_t>(n), delays_end_, gains_end_);
  int64_t fill_to = n0 + static_cast<int64_t>(n) + 4;
  if (tail_) {
    // The tail is made a whole partition at a time: feed up to the end of
    // the partition that holds this block's last sample.
    const int64_t partition = static_cast<int64_t>(LateReverberation::kPartition);
    const int64_t needed = n0 + static_cast<int64_t>(n) - first_sample_;
    fill_to = std::max(fill_to, first_sample_ + (needed + partition - 1) / partition * partition);
  }
  FillSignals(fill_to);

  const auto& images = model_.images();
  const float inv_n = 1.0f / static_cast<float>(n);
  planar_.assign(q * n, 0.0f);
  for (size_t i = 0; i < images.size(); ++i) {
    for (size_t m = 0; m < q; ++m) {
      const size_t k = i * q + m;
      const float g0 = gains_start_[k], g1 = gains_end_[k];
      if (g0 == 0.0f && g1 == 0.0f) continue;
      const float d0 = delays_start_[k], dd = (delays_end_[k] - d0) * inv_n;
      const float dg = (g1 - g0) * inv_n;
      float* __restrict o = planar_.data() + m * n;
      // On the 4x grid, the read position of sample j is 4 (n0 + j) - e(j),
      // e = 4 * delay. Within a run of constant E = floor(e) the four taps
      // come from fixed phases at consecutive indices: contiguous reads.
      const float e0 = kOversample * d0, de = kOversample * dd;
      size_t j = 0;
      while (j < n) {
        const float fl = std::floor(e0 + de * static_cast<float>(j));
        size_t end = n;
        if (de > 0) end = std::min(n, static_cast<size_t>(std::max(0.0f, std::ceil((fl + 1.0f - e0) / de))));
        if (de < 0) end = std::min(n, static_cast<size_t>(std::max(0.0f, std::floor((fl - e0) / de) + 1.0f)));
        if (end <= j) end = j + 1;
        const int64_t big_e = static_cast<int64_t>(fl);
        // Tap t sits at fine index 4 (n0 + j) - E - 2 + t.
        const float* __restrict taps[4];
        for (int t = 0; t < 4; ++t) {
          const int64_t u = kOversample * (n0 + static_cast<int64_t>(j)) - big_e - 2 + t;
          const int64_t i_base = u >= 0 ? u / kOversample : -((-u + kOversample - 1) / kOversample);
          const int r = static_cast<int>(u - i_base * kOversample);
          taps[t] = lines_[images[i].source][r].data() + (static_cast<size_t>(i_base) & line_mask_);
        }
        const float* __restrict x0 = taps[0];
        const float* __restrict x1 = taps[1];
        const float* __restrict x2 = taps[2];
        const float* __restrict x3 = taps[3];
        const size_t count = end - j;
        for (size_t t = 0; t < count; ++t) {
          const float jf = static_cast<float>(j + t);
          const float f = 1.0f - (e0 + de * jf - fl);  // fraction after tap 1
          const float fm1 = f - 1.0f, fm2 = f - 2.0f, fp1 = f + 1.0f;
          const float v = -f * fm1 * fm2 * (1.0f / 6.0f) * x0[t] + fp1 * fm1 * fm2 * 0.5f * x1[t] -
                          fp1 * f * fm2 * 0.5f * x2[t] + fp1 * f * fm1 * (1.0f / 6.0f) * x3[t];
          o[j + t] += (g0 + dg * jf) * v;
        }
        j = end;
      }
    }
  }
  for (size_t m = 0; m < q; ++m)
    for (size_t j = 0; j < n; ++j) out[j * q + m] = planar_[m * n + j];
  if (tail_) {
    const int64_t behind = n0 - (first_sample_ + tail_->samples_taken());  // the lead-in, once
    if (behind > 0) tail_->Take(nullptr, static_cast<size_t>(behind));
    tail_->Take(out, n);
  }

  // Noise.
  const double nominal_speed = scenario_.robot.speed;
  for (size_t j = 0; j < n; ++j) {
    const double u = static_cast<double>(j) / static_cast<double>(n);
    const double speed = speed_start + u * (speed_end - speed_start);
    const float self = static_cast<float>(self_noise_pascal_ * std::min(1.0, std::abs(speed) / nominal_speed));
    const float bg = static_cast<float>(background_pascal_);
    for (size_t m = 0; m < q; ++m) {
      float v = bg * background_[m].Next();
      const float s = self_noise_[m].Next();  // drawn always, so the stream is independent of motion
      v += self * s;
      out[j * q + m] += v;
    }
  }
  std::swap(delays_start_, delays_end_);
  std::swap(gains_start_, gains_end_);
  sample_ += static_cast<int64_t>(n);
}

}  // namespace sonomap::sim
