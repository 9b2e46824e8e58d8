#include "robot_agent/doa/doa_pipeline.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <numeric>

namespace sonomap::doa {

Result<std::unique_ptr<DoaPipeline>> DoaPipeline::Create(const DoaOptions& options, int batch,
                                                         const PeakOptions& peaks) {
  SONOMAP_RETURN_IF_ERROR(options.Validate());
  if (batch < 1) return Status::Error("batch: expected an integer >= 1, got " + std::to_string(batch));
  return std::unique_ptr<DoaPipeline>(new DoaPipeline(options, batch, peaks));
}

DoaPipeline::DoaPipeline(const DoaOptions& options, int batch, const PeakOptions& peaks)
    : options_(options),
      batch_(batch),
      peak_options_(peaks),
      q_(static_cast<int>(options.mics.size())),
      f_(options.bins()),
      m_(q_ * (q_ - 1) / 2),
      l_(options.frames_per_scan),
      stft_(options),
      steering_(options, options.method == Method::kMusic ? SteeringTable::Layout::kBinMajor
                                                          : SteeringTable::Layout::kPairMajor),
      re_(q_, f_),
      im_(q_, f_),
      diagonal_(static_cast<size_t>(batch), 0.0),
      first_sample_(static_cast<size_t>(batch), 0),
      end_sample_(static_cast<size_t>(batch), 0),
      half_a_(steering_.rows(), batch),
      half_b_(steering_.rows(), batch) {
  if (options.method == Method::kMusic)
    snapshots_.assign(static_cast<size_t>(batch), std::vector<Eigen::MatrixXcf>(static_cast<size_t>(f_), Eigen::MatrixXcf::Zero(q_, l_)));
  else
    pair_re_ = pair_im_ = ColMatrixXf::Zero(m_ * f_, batch);
}

void DoaPipeline::Push(const float* interleaved, size_t frames, std::vector<AudioScan>& scans) {
  stft_.Push(interleaved, frames, [&](const SpectraMatrix& spectra, int64_t first_sample) {
    OnFrame(spectra, first_sample);
    if (frames_in_scan_ == l_) {
      frames_in_scan_ = 0;
      if (++scans_in_batch_ == batch_) ComputeBatch(scans);
    }
  });
}

void DoaPipeline::Flush(std::vector<AudioScan>& scans) {
  if (scans_in_batch_ > 0) ComputeBatch(scans);
}

void DoaPipeline::OnFrame(const SpectraMatrix& spectra, int64_t first_sample) {
  const int slot = scans_in_batch_;
  const auto s = static_cast<size_t>(slot);
  if (frames_in_scan_ == 0) {
    first_sample_[s] = first_sample;
    if (options_.method != Method::kMusic) {
      pair_re_.col(slot).setZero();
      pair_im_.col(slot).setZero();
      diagonal_[s] = 0;
    }
  }
  end_sample_[s] = first_sample + options_.window_samples();
  const int frame = frames_in_scan_++;

  if (options_.method == Method::kMusic) {
    for (int k = 0; k < f_; ++k) snapshots_[s][static_cast<size_t>(k)].col(frame) = spectra.col(k);
    return;
  }
  re_ = spectra.real();
  im_ = spectra.imag();
  if (options_.method == Method::kSrpPhat) {
    // Unit magnitude per bin and microphone: what is left is the phase.
    const Eigen::ArrayXXf magnitude = (re_.array().square() + im_.array().square()).sqrt();
    const Eigen::ArrayXXf inverse = (magnitude > 0).select(magnitude.inverse(), 0.0f);
    re_.array() *= inverse;
    im_.array() *= inverse;
  }
  // Pair cross-spectra R_p(f) = X_a conj(X_b), a < b, summed over the scan:
  // for each pair, all bins in one contiguous run.
  const double diag = static_cast<double>(re_.squaredNorm() + im_.squaredNorm());
  float* __restrict out_re = pair_re_.col(slot).data();
  float* __restrict out_im = pair_im_.col(slot).data();
  int p = 0;
  for (int a = 0; a < q_; ++a) {
    const float* ar = re_.row(a).data();
    const float* ai = im_.row(a).data();
    for (int b = a + 1; b < q_; ++b, ++p) {
      const float* br = re_.row(b).data();
      const float* bi = im_.row(b).data();
      float* __restrict pr = out_re + static_cast<size_t>(p) * static_cast<size_t>(f_);
      float* __restrict pi = out_im + static_cast<size_t>(p) * static_cast<size_t>(f_);
      for (int k = 0; k < f_; ++k) {
        pr[k] += ar[k] * br[k] + ai[k] * bi[k];
        pi[k] += ai[k] * br[k] - ar[k] * bi[k];
      }
    }
  }
  diagonal_[s] += diag;
}

void DoaPipeline::ComputeBatch(std::vector<AudioScan>& scans) {
  const int count = scans_in_batch_;
  scans_in_batch_ = 0;
  std::vector<AudioScan> batch(static_cast<size_t>(count));
  for (int s = 0; s < count; ++s) {
    AudioScan& scan = batch[static_cast<size_t>(s)];
    scan.method = options_.method;
    scan.first_sample = first_sample_[static_cast<size_t>(s)];
    scan.end_sample = end_sample_[static_cast<size_t>(s)];
    scan.powers.resize(static_cast<size_t>(options_.azimuths));
  }
  if (options_.method == Method::kMusic) {
    ComputeMusic(count, batch);
  } else {
    // All scans of the batch in two products: (rows x P F) * (P F x batch).
    half_a_.noalias() = steering_.cos_table() * pair_re_;
    half_b_.noalias() = steering_.sin_table() * pair_im_;
    const double q2 = static_cast<double>(q_) * q_;
    // SRP: calibrated to the band's mean-square pressure; PHAT: coherence
    // in [0, 1], 1 for one plane wave.
    const double scale = options_.method == Method::kSrp
                             ? 2.0 / (options_.window_samples() * stft_.window_energy()) / l_ / q2
                             : 1.0 / (static_cast<double>(l_) * q2 * f_);
    for (int s = 0; s < count; ++s) {
      AudioScan& scan = batch[static_cast<size_t>(s)];
      scan.calibrated = options_.method == Method::kSrp;
      steering_.Combine(half_a_, half_b_, s, diagonal_[static_cast<size_t>(s)], [&](int i, double v) {
        scan.powers[static_cast<size_t>(i)] = static_cast<float>(std::max(0.0, scale * v));
      });
    }
  }
  for (auto& scan : batch) {
    scan.peaks = FindPeaks(scan.powers, peak_options_);
    scans.push_back(std::move(scan));
  }
}

namespace {

// Minimum description length (Wax & Kailath 1985) on eigenvalues sorted in
// descending order, from `snapshots` frames: the number of sources.
int EstimateSources(const std::vector<double>& descending, int snapshots, int max_sources) {
  const int q = static_cast<int>(descending.size());
  int best_k = 1;
  double best = std::numeric_limits<double>::infinity();
  for (int k = 0; k <= max_sources; ++k) {
    double log_geo = 0, arith = 0;
    for (int i = k; i < q; ++i) {
      const double v = std::max(descending[static_cast<size_t>(i)], 1e-12 * descending[0]);
      log_geo += std::log(v);
      arith += v;
    }
    const int n = q - k;
    log_geo /= n;
    arith /= n;
    const double mdl = -snapshots * n * (log_geo - std::log(arith)) + 0.5 * k * (2 * q - k) * std::log(snapshots);
    if (mdl < best) {
      best = mdl;
      best_k = k;
    }
  }
  return std::max(1, best_k);
}

}  // namespace

void DoaPipeline::ComputeMusic(int count, std::vector<AudioScan>& batch) {
  // The signal subspace of R = X X^H / L (X: Q x L snapshots) per bin. With
  // fewer snapshots than microphones it comes from the L x L Gram matrix
  // X^H X (same nonzero eigenvalues; eigenvectors u = X v / sqrt(lambda)),
  // which is cheaper and exact.
  const bool gram = l_ < q_;
  const int rank = std::min(q_, l_);
  // [slot][bin]: the eigenvalues (descending) and unit eigenvectors (Q x rank).
  std::vector<std::vector<Eigen::VectorXf>> values(static_cast<size_t>(count), std::vector<Eigen::VectorXf>(static_cast<size_t>(f_)));
  std::vector<std::vector<Eigen::MatrixXcf>> vectors(static_cast<size_t>(count), std::vector<Eigen::MatrixXcf>(static_cast<size_t>(f_)));
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXcf> solver(rank);
  std::vector<int> subspace(static_cast<size_t>(count));
  for (int s = 0; s < count; ++s) {
    std::vector<double> mean_eigenvalues(static_cast<size_t>(q_), 0.0);
    for (int k = 0; k < f_; ++k) {
      const Eigen::MatrixXcf& x = snapshots_[static_cast<size_t>(s)][static_cast<size_t>(k)];
      solver.compute(gram ? Eigen::MatrixXcf(x.adjoint() * x) : Eigen::MatrixXcf(x * x.adjoint()));
      Eigen::VectorXf lambda = solver.eigenvalues().reverse();  // descending
      Eigen::MatrixXcf u = solver.eigenvectors().rowwise().reverse();
      if (gram) {
        u = x * u;
        for (int i = 0; i < rank; ++i) {
          const float norm = u.col(i).norm();
          if (norm > 0) u.col(i) /= norm;
        }
      }
      const double trace = std::max(1e-30, static_cast<double>(lambda.sum()));
      for (int i = 0; i < rank; ++i) mean_eigenvalues[static_cast<size_t>(i)] += std::max(0.0f, lambda(i)) / trace / f_;
      values[static_cast<size_t>(s)][static_cast<size_t>(k)] = std::move(lambda);
      vectors[static_cast<size_t>(s)][static_cast<size_t>(k)] = std::move(u);
    }
    // At most Q - 1 sources, and fewer than the snapshots: beyond that there
    // is no noise subspace to speak of.
    const int max_sources = std::max(1, std::min(q_ - 1, l_ - 1));
    subspace[static_cast<size_t>(s)] = options_.music_sources > 0
                                           ? options_.music_sources
                                           : EstimateSources(mean_eigenvalues, l_, max_sources);
    batch[static_cast<size_t>(s)].music_sources = subspace[static_cast<size_t>(s)];
  }

  // Per bin, for every scan of the batch: the noise projector
  // P = I - U_s U_s^H, whose quadratic form a^H P a has the SRP's pair
  // structure: trace(P) + table_bin . c(P). One product per bin for the
  // whole batch, so each bin's block of the table is read once.
  ColMatrixXf c_re(m_, count), c_im(m_, count);
  RowMatrixXf a(steering_.rows(), count), b(steering_.rows(), count);
  std::vector<double> den(static_cast<size_t>(options_.azimuths));
  std::vector<std::vector<double>> sum(static_cast<size_t>(count), std::vector<double>(static_cast<size_t>(options_.azimuths), 0.0));
  for (int k = 0; k < f_; ++k) {
    for (int s = 0; s < count; ++s) {
      const Eigen::MatrixXcf us = vectors[static_cast<size_t>(s)][static_cast<size_t>(k)].leftCols(subspace[static_cast<size_t>(s)]);
      int p = 0;
      for (int a = 0; a < q_; ++a)
        for (int b = a + 1; b < q_; ++b, ++p) {
          const std::complex<float> v = -us.row(a).dot(us.row(b));  // -(U_s U_s^H)(a, b); dot conjugates its first argument
          c_re(p, s) = v.real();
          c_im(p, s) = -v.imag();
        }
    }
    a.noalias() = steering_.cos_block(k) * c_re;
    b.noalias() = steering_.sin_block(k) * c_im;
    for (int s = 0; s < count; ++s) {
      double peak = 0;
      steering_.Combine(a, b, s, q_ - subspace[static_cast<size_t>(s)], [&](int i, double v) {
        den[static_cast<size_t>(i)] = 1.0 / std::max(1e-9, v);
        peak = std::max(peak, den[static_cast<size_t>(i)]);
      });
      for (int i = 0; i < options_.azimuths; ++i) sum[static_cast<size_t>(s)][static_cast<size_t>(i)] += den[static_cast<size_t>(i)] / peak;
    }
  }
  for (int s = 0; s < count; ++s)
    for (int i = 0; i < options_.azimuths; ++i)
      batch[static_cast<size_t>(s)].powers[static_cast<size_t>(i)] = static_cast<float>(sum[static_cast<size_t>(s)][static_cast<size_t>(i)] / f_);
}

}  // namespace sonomap::doa
