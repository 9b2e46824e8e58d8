// DoA speed (the Direction-of-arrival issue), on one core: 16 channels at
// 48 kHz, 25 ms window, 10 ms hop, band 1-5 kHz, 360 azimuths, 10 scans a
// second, STFT included. Each benchmark processes one second of audio per
// iteration; `x_realtime` = audio seconds per CPU second and `GFLOPs` the
// arithmetic actually needed (counted analytically: see FlopsPerSecond)
// per CPU second. BM_PeakFma measures this core's practical peak with a
// register-resident FMA loop (the same -march as the DoA code), to compare.
//
//   build/bin/sonomap-bench-doa [--benchmark_filter=...]

#include <benchmark/benchmark.h>

#include <cmath>
#include <random>

#include "robot_agent/doa/doa_pipeline.h"
#include "tests/doa_reference.h"

namespace {

using namespace sonomap::doa;

DoaOptions Options(Method method, int mics, int azimuths) {
  DoaOptions o;
  o.method = method;
  o.array.sample_rate_hz = 48000;
  for (int i = 0; i < mics; ++i) {
    const double phi = 2 * M_PI * i / mics;
    o.array.microphones.emplace_back(0.155 * std::cos(phi), 0.155 * std::sin(phi), 0.9);
  }
  o.processing.azimuths = azimuths;
  o.processing.music_sources = 2;
  return o;
}

std::vector<float> Noise(size_t samples, int channels) {
  std::mt19937 rng(1);
  std::normal_distribution<float> n(0, 0.01f);
  std::vector<float> x(samples * static_cast<size_t>(channels));
  for (float& v : x) v = n(rng);
  return x;
}

// Floating-point operations one second of audio needs (a complex multiply-add
// = 8, a real one = 2; FFT: 2.5 N log2 N per real transform). SRP's scan
// counts what the pipeline does: the harmonic series' multiply-adds where it
// uses them (harmonic_steering.h), else the table's.
double FlopsPerSecond(const DoaOptions& o, const DoaPipeline& pipeline) {
  const double q = static_cast<double>(o.array.microphones.size()), m = q * (q - 1) / 2, f = o.bins();
  const double n = o.window_samples(), frames = o.array.sample_rate_hz / o.hop_samples(), scans = frames / o.processing.frames_per_scan;
  const double stft = frames * q * (2.5 * n * std::log2(n) + n);
  if (o.method == Method::kMusic) {
    const double covariance = frames * f * q * q * 8;  // outer products
    const double eigen = scans * f * 9 * q * q * q * 4;  // ~9 Q^3 complex flops per Hermitian eigensolve
    const double projector = scans * f * q * q * q * 8;
    const double scan = scans * f * o.processing.azimuths * 2 * m * 2;
    return stft + covariance + eigen + projector + scan;
  }
  const double pairs = frames * f * m * 8;
  const HarmonicSteering* harmonics = pipeline.harmonics();
  const double scan = harmonics != nullptr ? scans * 2 * harmonics->multiply_adds()
                                           : scans * o.processing.azimuths * 2 * m * f * 2;
  return stft + pairs + scan;
}

void Run(benchmark::State& state, Method method, int mics, int azimuths, int batch) {
  const DoaOptions o = Options(method, mics, azimuths);
  auto pipeline = DoaPipeline::Create(o, batch);
  if (!pipeline.ok()) {
    state.SkipWithError(pipeline.message().c_str());
    return;
  }
  const auto audio = Noise(48000, mics);
  std::vector<PipelineScan> scans;
  for (auto _ : state) {
    (*pipeline)->Push(audio.data(), 48000, scans);
    benchmark::DoNotOptimize(scans.data());
    scans.clear();
  }
  state.counters["x_realtime"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["GFLOPs"] = benchmark::Counter(FlopsPerSecond(o, **pipeline) * 1e-9 * static_cast<double>(state.iterations()),
                                                benchmark::Counter::kIsRate);
  if (const HarmonicSteering* h = (*pipeline)->harmonics()) {
    // How much the series saves over the table, and up to which harmonic.
    state.counters["table_over_series"] = h->direct_multiply_adds() / h->multiply_adds();
    state.counters["harmonics"] = h->highest_harmonic();
  }
}

// Making a pipeline: the steering (table or series) is computed once per
// session and method.
void BM_Create(benchmark::State& state, Method method) {
  const DoaOptions o = Options(method, 16, 360);
  for (auto _ : state) benchmark::DoNotOptimize(DoaPipeline::Create(o, 10).ok());
}

void BM_Srp(benchmark::State& s) { Run(s, Method::kSrp, 16, 360, static_cast<int>(s.range(0))); }
void BM_SrpPhat(benchmark::State& s) { Run(s, Method::kSrpPhat, 16, 360, static_cast<int>(s.range(0))); }
void BM_Music(benchmark::State& s) { Run(s, Method::kMusic, 16, 360, static_cast<int>(s.range(0))); }
void BM_SrpMics(benchmark::State& s) { Run(s, Method::kSrp, static_cast<int>(s.range(0)), 360, 10); }
void BM_SrpAzimuths(benchmark::State& s) { Run(s, Method::kSrp, 16, static_cast<int>(s.range(0)), 10); }
void BM_MusicMics(benchmark::State& s) { Run(s, Method::kMusic, static_cast<int>(s.range(0)), 360, 10); }
void BM_MusicAzimuths(benchmark::State& s) { Run(s, Method::kMusic, 16, static_cast<int>(s.range(0)), 10); }

// The STFT alone, for the breakdown.
void BM_StftOnly(benchmark::State& state) {
  const DoaOptions o = Options(Method::kSrp, 16, 360);
  Stft stft(o);
  const auto audio = Noise(48000, 16);
  for (auto _ : state) stft.Push(audio.data(), 48000, [](const SpectraMatrix& s, int64_t) { benchmark::DoNotOptimize(s.data()); });
  state.counters["x_realtime"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

// The plain reference (tests/doa_reference.h): one second of audio.
void BM_Reference(benchmark::State& state, Method method) {
  const DoaOptions o = Options(method, 16, 360);
  const auto audio = Noise(48000, 16);
  for (auto _ : state) benchmark::DoNotOptimize(sonomap::doa::reference::Scans(o, audio).size());
  state.counters["x_realtime"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

// Practical peak: 8 independent FMA chains of 8-float vectors, in registers.
void BM_PeakFma(benchmark::State& state) {
  constexpr int kLanes = 64;
  for (auto _ : state) {
    float acc[kLanes], mul[kLanes];
    for (int i = 0; i < kLanes; ++i) acc[i] = 0.f, mul[i] = 1.0f + 1e-7f * i;
    for (int it = 0; it < 1000000; ++it)
#pragma GCC unroll 64
      for (int i = 0; i < kLanes; ++i) acc[i] = acc[i] * mul[i] + 1e-9f;
    benchmark::DoNotOptimize(acc);
  }
  state.counters["GFLOPs"] = benchmark::Counter(2.0 * kLanes * 1e6 * 1e-9 * static_cast<double>(state.iterations()),
                                                benchmark::Counter::kIsRate);
}

BENCHMARK(BM_PeakFma)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_StftOnly)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Srp)->Arg(1)->Arg(10)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SrpPhat)->Arg(1)->Arg(10)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Music)->Arg(1)->Arg(10)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Create, srp, Method::kSrp)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Create, music, Method::kMusic)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Reference, srp, Method::kSrp)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK_CAPTURE(BM_Reference, music, Method::kMusic)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK(BM_SrpMics)->Arg(4)->Arg(8)->Arg(16)->Arg(32)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SrpAzimuths)->Arg(72)->Arg(360)->Arg(1440)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MusicMics)->Arg(4)->Arg(8)->Arg(16)->Arg(32)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MusicAzimuths)->Arg(72)->Arg(360)->Arg(1440)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
