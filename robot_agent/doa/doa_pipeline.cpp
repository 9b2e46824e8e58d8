#include "robot_agent/doa/doa_pipeline.h"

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
      mics_(static_cast<int>(options.array.microphones.size())),
      bins_(options.bins()),
      pairs_(mics_ * (mics_ - 1) / 2),
      frames_per_scan_(options.processing.frames_per_scan),
      stft_(options),
      harmonics_(options.method == Method::kMusic ? nullptr : HarmonicSteering::Create(options, batch)),
      bin_harmonics_(options.method == Method::kMusic ? HarmonicSteering::CreatePerBin(options, batch)
                                                      : std::vector<std::unique_ptr<HarmonicSteering>>{}),
      steering_(harmonics_ != nullptr || !bin_harmonics_.empty()
                    ? nullptr
                    : std::make_unique<SteeringTable>(options, options.method == Method::kMusic
                                                                   ? SteeringTable::Layout::kBinMajor
                                                                   : SteeringTable::Layout::kPairMajor)),
      re_(mics_, bins_),
      im_(mics_, bins_),
      diagonal_(static_cast<size_t>(batch), 0.0),
      first_sample_(static_cast<size_t>(batch), 0),
      end_sample_(static_cast<size_t>(batch), 0) {
  if (steering_ != nullptr && options.method != Method::kMusic) {
    half_a_.resize(steering_->rows(), batch);
    half_b_.resize(steering_->rows(), batch);
  }
  if (options.method == Method::kMusic) {
    const auto slots = static_cast<size_t>(batch);
    const auto bins = static_cast<size_t>(bins_);
    const int rank = std::min(mics_, frames_per_scan_);
    snapshots_.assign(slots, std::vector<Eigen::MatrixXcf>(bins, Eigen::MatrixXcf::Zero(mics_, frames_per_scan_)));
    music_vectors_.assign(slots, std::vector<Eigen::MatrixXcf>(bins, Eigen::MatrixXcf::Zero(mics_, rank)));
    music_covariance_.resize(rank, rank);
    music_projected_.resize(mics_, rank);
    music_tridiagonals_.assign(bins, HermitianTridiagonal(rank));
    music_z_.assign(bins, Eigen::MatrixXd::Zero(rank, rank));
    music_top_.resize(rank, rank);
    music_mean_eigenvalues_.assign(static_cast<size_t>(mics_), 0.0);
    music_subspace_.assign(slots, 0);
    music_c_re_.resize(pairs_, batch);
    music_c_im_.resize(pairs_, batch);
    if (steering_ != nullptr) {
      music_a_.resize(steering_->rows(), batch);
      music_b_.resize(steering_->rows(), batch);
    }
    music_w_.resize(mics_, mics_);
    music_den_.assign(static_cast<size_t>(options.processing.azimuths), 0.0f);
    music_sum_.assign(slots, std::vector<double>(static_cast<size_t>(options.processing.azimuths), 0.0));
  } else {
    pair_re_ = pair_im_ = ColMatrixXf::Zero(pairs_ * bins_, batch);
  }
}

void DoaPipeline::Push(const float* interleaved, size_t frames, std::vector<PipelineScan>& scans) {
  stft_.Push(interleaved, frames, [&](const SpectraMatrix& spectra, int64_t first_sample) {
    OnFrame(spectra, first_sample);
    if (frames_in_scan_ == frames_per_scan_) {
      frames_in_scan_ = 0;
      if (++scans_in_batch_ == batch_) ComputeBatch(scans);
    }
  });
}

void DoaPipeline::Flush(std::vector<PipelineScan>& scans) {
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
    for (int k = 0; k < bins_; ++k) snapshots_[s][static_cast<size_t>(k)].col(frame) = spectra.col(k);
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
  for (int a = 0; a < mics_; ++a) {
    const float* ar = re_.row(a).data();
    const float* ai = im_.row(a).data();
    for (int b = a + 1; b < mics_; ++b, ++p) {
      const float* br = re_.row(b).data();
      const float* bi = im_.row(b).data();
      float* __restrict pr = out_re + static_cast<size_t>(p) * static_cast<size_t>(bins_);
      float* __restrict pi = out_im + static_cast<size_t>(p) * static_cast<size_t>(bins_);
      for (int k = 0; k < bins_; ++k) {
        pr[k] += ar[k] * br[k] + ai[k] * bi[k];
        pi[k] += ai[k] * br[k] - ar[k] * bi[k];
      }
    }
  }
  diagonal_[s] += diag;
}

void DoaPipeline::ComputeBatch(std::vector<PipelineScan>& scans) {
  const int count = scans_in_batch_;
  scans_in_batch_ = 0;
  std::vector<PipelineScan> batch(static_cast<size_t>(count));
  for (int s = 0; s < count; ++s) {
    PipelineScan& scan = batch[static_cast<size_t>(s)];
    scan.method = options_.method;
    scan.first_sample = first_sample_[static_cast<size_t>(s)];
    scan.end_sample = end_sample_[static_cast<size_t>(s)];
    scan.powers.resize(static_cast<size_t>(options_.processing.azimuths));
  }
  if (options_.method == Method::kMusic) {
    ComputeMusic(count, batch);
  } else {
    const double q2 = static_cast<double>(mics_) * mics_;
    // SRP: calibrated to the band's mean-square pressure; PHAT: coherence
    // in [0, 1], 1 for one plane wave.
    const double scale = options_.method == Method::kSrp
                             ? 2.0 / (options_.window_samples() * stft_.window_energy()) / frames_per_scan_ / q2
                             : 1.0 / (static_cast<double>(frames_per_scan_) * q2 * bins_);
    if (harmonics_ != nullptr) harmonics_->Evaluate(pair_re_, pair_im_, count);
    else {
      // All scans of the batch in two products: (rows x P F) * (P F x batch).
      half_a_.noalias() = steering_->cos_table() * pair_re_;
      half_b_.noalias() = steering_->sin_table() * pair_im_;
    }
    for (int s = 0; s < count; ++s) {
      PipelineScan& scan = batch[static_cast<size_t>(s)];
      scan.calibrated = options_.method == Method::kSrp;
      const double diagonal = diagonal_[static_cast<size_t>(s)];
      const auto set = [&](int i, double v) { scan.powers[static_cast<size_t>(i)] = static_cast<float>(std::max(0.0, scale * v)); };
      if (harmonics_ != nullptr) {
        const float* pair_power = harmonics_->pair_power(s);
        for (int i = 0; i < options_.processing.azimuths; ++i) set(i, diagonal + pair_power[i]);
      } else {
        steering_->Combine(half_a_, half_b_, s, diagonal, set);
      }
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

void DoaPipeline::ComputeMusic(int count, std::vector<PipelineScan>& batch) {
  // The signal subspace of R = X X^H / L (X: Q x L snapshots) per bin. With
  // fewer snapshots than microphones it comes from the L x L Gram matrix
  // X^H X (same nonzero eigenvalues; eigenvectors u = X v / sqrt(lambda)),
  // which is cheaper and exact.
  const bool gram = frames_per_scan_ < mics_;
  const int rank = std::min(mics_, frames_per_scan_);
  for (int s = 0; s < count; ++s) {
    const auto slot = static_cast<size_t>(s);
    std::fill(music_mean_eigenvalues_.begin(), music_mean_eigenvalues_.end(), 0.0);
    for (int k = 0; k < bins_; ++k) {
      const Eigen::MatrixXcf& x = snapshots_[slot][static_cast<size_t>(k)];
      if (gram) music_covariance_ = (x.adjoint() * x).cast<std::complex<double>>();
      else music_covariance_ = (x * x.adjoint()).cast<std::complex<double>>();
      auto& tridiagonal = music_tridiagonals_[static_cast<size_t>(k)];
      tridiagonal.Compute(music_covariance_);
      music_diagonal_ = tridiagonal.diagonal();
      music_subdiagonal_ = tridiagonal.subdiagonal();
      music_solver_.computeFromTridiagonal(music_diagonal_, music_subdiagonal_);
      music_z_[static_cast<size_t>(k)] = music_solver_.eigenvectors();
      const auto& lambda = music_solver_.eigenvalues();  // ascending
      const double trace = std::max(1e-30, lambda.sum());
      for (int i = 0; i < rank; ++i)
        music_mean_eigenvalues_[static_cast<size_t>(i)] += std::max(0.0, lambda(rank - 1 - i)) / trace / bins_;
    }
    // At most Q - 1 sources, and fewer than the snapshots: beyond that there
    // is no noise subspace to speak of.
    const int max_sources = std::max(1, std::min(mics_ - 1, frames_per_scan_ - 1));
    const int sources = options_.processing.music_sources > 0
                            ? options_.processing.music_sources
                            : EstimateSources(music_mean_eigenvalues_, frames_per_scan_, max_sources);
    music_subspace_[slot] = sources;
    batch[slot].music_sources = sources;
    std::fill(music_sum_[slot].begin(), music_sum_[slot].end(), 0.0);

    // The signal subspace's unit eigenvectors, descending: Q times the
    // tridiagonal matrix's top `sources` eigenvectors (Q applied as its
    // reflectors, without forming it), then, from the Gram matrix, X v / |X v|.
    const int top = std::min(sources, rank);
    auto vectors = music_top_.leftCols(top);
    for (int k = 0; k < bins_; ++k) {
      const Eigen::MatrixXd& z = music_z_[static_cast<size_t>(k)];
      for (int i = 0; i < top; ++i) vectors.col(i) = z.col(rank - 1 - i).cast<std::complex<double>>();
      music_tridiagonals_[static_cast<size_t>(k)].ApplyQ(vectors);
      Eigen::MatrixXcf& u = music_vectors_[slot][static_cast<size_t>(k)];
      if (gram) {
        const Eigen::MatrixXcf& x = snapshots_[slot][static_cast<size_t>(k)];
        auto projected = music_projected_.leftCols(top);
        projected.noalias() = x * vectors.cast<std::complex<float>>();
        for (int i = 0; i < top; ++i) {
          const float norm = projected.col(i).norm();
          if (norm > 0) u.col(i) = projected.col(i) / norm;
          else u.col(i) = projected.col(i);
        }
      } else {
        u.leftCols(top) = vectors.cast<std::complex<float>>();
      }
    }
  }

  // Per bin, for every scan of the batch: the noise projector
  // P = I - U_s U_s^H, whose quadratic form a^H P a has the SRP's pair
  // structure: trace(P) + table_bin . c(P). One product per bin for the
  // whole batch, so each bin's block of the table is read once.
  const int azimuths = options_.processing.azimuths;
  for (int k = 0; k < bins_; ++k) {
    for (int s = 0; s < count; ++s) {
      const auto us = music_vectors_[static_cast<size_t>(s)][static_cast<size_t>(k)].leftCols(music_subspace_[static_cast<size_t>(s)]);
      // One product for every pair: (U_s U_s^H)(b, a) = conj((U_s U_s^H)(a, b)).
      music_w_.noalias() = us * us.adjoint();
      int p = 0;
      for (int a = 0; a < mics_; ++a)
        for (int b = a + 1; b < mics_; ++b, ++p) {
          const std::complex<float> w = music_w_(b, a);  // the pair's coefficient is -conj(P's (a, b))
          music_c_re_(p, s) = -w.real();
          music_c_im_(p, s) = w.imag();
        }
    }
    HarmonicSteering* series = bin_harmonics_.empty() ? nullptr : bin_harmonics_[static_cast<size_t>(k)].get();
    if (series != nullptr) {
      series->Evaluate(music_c_re_, music_c_im_, count);
    } else {
      // Coefficient by coefficient (no packing): a GEMM would repack this
      // bin's block of the table for a product only `count` columns wide.
      music_a_.leftCols(count).noalias() = steering_->cos_block(k).lazyProduct(music_c_re_.leftCols(count));
      music_b_.leftCols(count).noalias() = steering_->sin_block(k).lazyProduct(music_c_im_.leftCols(count));
    }
    for (int s = 0; s < count; ++s) {
      // a^H P a = trace(P) + the pair part (steering.h: A +- B for theta and
      // theta + pi from the table).
      const float trace = static_cast<float>(mics_ - music_subspace_[static_cast<size_t>(s)]);
      float* den = music_den_.data();
      if (series != nullptr) {
        const float* pair = series->pair_power(s);
        for (int i = 0; i < azimuths; ++i) den[i] = 1.0f / std::max(1e-9f, trace + pair[i]);
      } else {
        const int half = steering_->rows();
        const float* a = music_a_.col(s).data();
        const float* b = music_b_.col(s).data();
        for (int i = 0; i < half; ++i) den[i] = 1.0f / std::max(1e-9f, trace + a[i] + b[i]);
        if (steering_->antipodal())
          for (int i = 0; i < half; ++i) den[half + i] = 1.0f / std::max(1e-9f, trace + a[i] - b[i]);
      }
      const double to_peak = 1.0 / *std::max_element(music_den_.begin(), music_den_.end());
      auto& sum = music_sum_[static_cast<size_t>(s)];
      for (int i = 0; i < azimuths; ++i) sum[static_cast<size_t>(i)] += den[i] * to_peak;
    }
  }
  for (int s = 0; s < count; ++s)
    for (int i = 0; i < azimuths; ++i)
      batch[static_cast<size_t>(s)].powers[static_cast<size_t>(i)] =
          static_cast<float>(music_sum_[static_cast<size_t>(s)][static_cast<size_t>(i)] / bins_);
}

}  // namespace sonomap::doa
