#pragma once
// A plain, obviously correct DoA, written from the definitions and nothing
// else: a direct DFT of each windowed frame (no FFT), a delay-and-sum
// beamformer per frame, bin and azimuth (no cross-spectra, no steering
// table), and MUSIC from a double-precision eigendecomposition with the
// pseudo-spectrum 1 / |E_n^H a|^2. The fast pipeline (robot_agent/doa) must
// match it; the benchmark reports how much faster the pipeline is.

#include <Eigen/Dense>
#include <cmath>
#include <complex>
#include <vector>

#include "robot_agent/doa/doa_options.h"

namespace sonomap::doa::reference {

using cd = std::complex<double>;

// Scans of `audio` (interleaved, Q channels); one vector of powers per scan.
// MUSIC needs options.processing.music_sources > 0 here.
inline std::vector<std::vector<double>> Scans(const DoaOptions& o, const std::vector<float>& audio) {
  const int q = static_cast<int>(o.array.microphones.size()), n = o.window_samples(), hop = o.hop_samples();
  const int64_t samples = static_cast<int64_t>(audio.size()) / q;
  std::vector<double> w(static_cast<size_t>(n));
  double energy = 0;
  for (int i = 0; i < n; ++i) {
    w[static_cast<size_t>(i)] = 0.5 - 0.5 * std::cos(2 * M_PI * i / n);
    energy += w[static_cast<size_t>(i)] * w[static_cast<size_t>(i)];
  }
  const double bin_hz = o.array.sample_rate_hz / n;
  std::vector<std::vector<double>> scans;
  std::vector<double> power(static_cast<size_t>(o.processing.azimuths));
  std::vector<Eigen::MatrixXcd> cov(static_cast<size_t>(o.bins()), Eigen::MatrixXcd::Zero(q, q));
  int frames = 0;
  for (int64_t start = 0; start + n <= samples; start += hop) {
    // X[q][k]: direct DFT at the band's bins.
    Eigen::MatrixXcd x(q, o.bins());
    for (int c = 0; c < q; ++c)
      for (int k = 0; k < o.bins(); ++k) {
        const int bin = o.bin_min() + k;
        cd acc = 0;
        for (int i = 0; i < n; ++i)
          acc += w[static_cast<size_t>(i)] * audio[static_cast<size_t>((start + i) * q + c)] *
                 std::polar(1.0, -2 * M_PI * bin * i / n);
        if (o.method == Method::kSrpPhat && std::abs(acc) > 0) acc /= std::abs(acc);
        x(c, k) = acc;
      }
    if (frames == 0) std::fill(power.begin(), power.end(), 0.0);
    for (int k = 0; k < o.bins(); ++k) {
      if (o.method == Method::kMusic) {
        cov[static_cast<size_t>(k)] += x.col(k) * x.col(k).adjoint();
        continue;
      }
      const double f = (o.bin_min() + k) * bin_hz;
      for (int a = 0; a < o.processing.azimuths; ++a) {
        const double th = 2 * M_PI * a / o.processing.azimuths;
        cd y = 0;
        for (int c = 0; c < q; ++c) {
          const double delay = (o.array.microphones[c].x() * std::cos(th) + o.array.microphones[c].y() * std::sin(th)) / o.processing.speed_of_sound;
          y += x(c, k) * std::polar(1.0, -2 * M_PI * f * delay);  // undo the advance of a wave from th
        }
        y /= q;
        power[static_cast<size_t>(a)] += std::norm(y);
      }
    }
    if (++frames < o.processing.frames_per_scan) continue;
    frames = 0;
    std::vector<double> scan(static_cast<size_t>(o.processing.azimuths), 0.0);
    if (o.method == Method::kMusic) {
      for (int k = 0; k < o.bins(); ++k) {
        const double f = (o.bin_min() + k) * bin_hz;
        Eigen::SelfAdjointEigenSolver<Eigen::MatrixXcd> eig(cov[static_cast<size_t>(k)]);
        const Eigen::MatrixXcd en = eig.eigenvectors().leftCols(q - o.processing.music_sources);
        std::vector<double> pk(static_cast<size_t>(o.processing.azimuths));
        double peak = 0;
        for (int a = 0; a < o.processing.azimuths; ++a) {
          const double th = 2 * M_PI * a / o.processing.azimuths;
          Eigen::VectorXcd steer(q);
          for (int c = 0; c < q; ++c)
            steer(c) = std::polar(1.0, 2 * M_PI * f * (o.array.microphones[c].x() * std::cos(th) + o.array.microphones[c].y() * std::sin(th)) / o.processing.speed_of_sound);
          pk[static_cast<size_t>(a)] = 1.0 / (en.adjoint() * steer).squaredNorm();
          peak = std::max(peak, pk[static_cast<size_t>(a)]);
        }
        for (int a = 0; a < o.processing.azimuths; ++a) scan[static_cast<size_t>(a)] += pk[static_cast<size_t>(a)] / peak / o.bins();
        cov[static_cast<size_t>(k)].setZero();
      }
    } else {
      const double scale = o.method == Method::kSrp ? 2.0 / (n * energy) / o.processing.frames_per_scan
                                                    : 1.0 / (o.processing.frames_per_scan * o.bins());
      for (int a = 0; a < o.processing.azimuths; ++a) scan[static_cast<size_t>(a)] = scale * power[static_cast<size_t>(a)];
    }
    scans.push_back(std::move(scan));
  }
  return scans;
}

}  // namespace sonomap::doa::reference
