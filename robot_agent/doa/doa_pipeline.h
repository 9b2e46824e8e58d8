#pragma once
// Audio in, audio scans out: STFT -> per-scan cross-spectra -> SRP,
// SRP-PHAT or MUSIC over the azimuth grid -> peaks.
//
// SRP (paper 1, eq. 1-2, no phase transform): the delay-and-sum power
// averaged over the band and the scan's L frames, computed from the pair
// cross-spectra with the steering table (one matrix product). Calibration:
//   J(theta) = 2 / (N * sum(w^2)) * (1/L) sum_t sum_f |(1/Q) sum_q X_q e^{...}|^2,
// the mean-square pressure in the band (Pa^2) of what arrives from theta: for
// a plane wave whose band-limited part has mean square p^2, J peaks at p^2 (so
// 10 log10(J / (20 uPa)^2) reads its band SPL). The paper's P averages over
// bins instead; the two differ by the constant 2 #F / (N sum w^2).
// SRP-PHAT: the same with every X_q(f, t) normalised to unit magnitude
// (coherence, dimensionless, 1 for a perfectly coherent plane wave).
// MUSIC (paper 2): per bin, the spatial covariance over the scan's frames,
// its noise subspace (the Q - K smallest eigenvectors; K given, or estimated
// by MDL on the band-averaged eigenvalues), the pseudo-spectrum
// 1 / (a^H E_n E_n^H a) normalised to a maximum of 1 per bin (NormMUSIC) and
// averaged over the band (incoherent combination, dimensionless in [0, 1]).
//
// SRP's pair sums and MUSIC's per-bin quadratic forms go through the
// azimuthal Fourier series of the steering (harmonic_steering.h) when it is
// cheaper than the table, which it is for any even number of azimuths
// against a moderate aperture; else through the table (steering.h).
//
// Scans are computed `batch` at a time (one matrix-matrix product instead of
// one matrix-vector product per scan: the steering table is read once per
// batch). batch = 1 gives each scan as soon as its last frame is in.

#include <Eigen/Eigenvalues>
#include <cstdint>
#include <memory>
#include <vector>

#include "robot_agent/doa/doa_options.h"
#include "robot_agent/doa/harmonic_steering.h"
#include "robot_agent/doa/hermitian_tridiagonal.h"
#include "robot_agent/doa/peaks.h"
#include "robot_agent/doa/steering.h"
#include "robot_agent/doa/stft.h"

namespace sonomap::doa {

// One scan as the pipeline makes it, placed by its samples. The frame
// builder stamps it with its time and unit into a sensor::AudioScan, the
// type every other part of Sonomap reads (the two names keep them apart).
struct PipelineScan {
  Method method = Method::kSrp;
  bool calibrated = false;       // true: powers in Pa^2 (SRP); false: dimensionless
  int64_t first_sample = 0;      // first sample of the scan's first frame
  int64_t end_sample = 0;        // one past the last sample of its last frame
  std::vector<float> powers;     // one per azimuth, azimuth i = 2 pi i / N
  std::vector<Peak> peaks;       // strongest first
  int music_sources = 0;         // MUSIC: the subspace size used
  // The scan's time: the centre of its samples, in samples.
  double centre_sample() const { return 0.5 * static_cast<double>(first_sample + end_sample - 1); }
};

class DoaPipeline {
 public:
  static Result<std::unique_ptr<DoaPipeline>> Create(const DoaOptions& options, int batch = 1,
                                                     const PeakOptions& peaks = {});

  // Feeds interleaved audio (frames x Q); appends the scans completed.
  void Push(const float* interleaved, size_t frames, std::vector<PipelineScan>& scans);
  // Computes the scans still waiting in a partial batch.
  void Flush(std::vector<PipelineScan>& scans);

  const DoaOptions& options() const { return options_; }
  // SRP and SRP-PHAT: the series, or nullptr where the table serves.
  const HarmonicSteering* harmonics() const { return harmonics_.get(); }
  // MUSIC: one series per bin, or none where the table serves.
  const std::vector<std::unique_ptr<HarmonicSteering>>& bin_harmonics() const { return bin_harmonics_; }

 private:
  using ColMatrixXf = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor>;
  DoaPipeline(const DoaOptions& options, int batch, const PeakOptions& peaks);
  void OnFrame(const SpectraMatrix& spectra, int64_t first_sample);
  void ComputeBatch(std::vector<PipelineScan>& scans);
  void ComputeMusic(int count, std::vector<PipelineScan>& batch);

  const DoaOptions options_;
  const int batch_;
  const PeakOptions peak_options_;
  const int mics_, bins_, pairs_, frames_per_scan_;
  Stft stft_;
  std::unique_ptr<HarmonicSteering> harmonics_;                   // SRP, where it pays
  std::vector<std::unique_ptr<HarmonicSteering>> bin_harmonics_;  // MUSIC, one per bin, where it pays
  std::unique_ptr<SteeringTable> steering_;                       // otherwise

  int frames_in_scan_ = 0;
  int scans_in_batch_ = 0;
  // The frame's spectra split into real and imaginary parts, Q x bins.
  RowMatrixXf re_, im_;
  // SRP: per batch slot (column), the scan's pair cross-spectra summed over
  // its frames, real and imaginary parts, in the steering tables' column
  // order (one contiguous column per scan).
  ColMatrixXf pair_re_, pair_im_;
  std::vector<double> diagonal_;  // per slot: sum over bins and mics of |X_q|^2
  // MUSIC: per slot, the scan's snapshots: [slot][bin] is Q x L.
  std::vector<std::vector<Eigen::MatrixXcf>> snapshots_;
  // MUSIC's working storage, sized once (the per-scan path allocates nothing):
  // per [slot][bin] the unit eigenvectors, descending (Q x rank); the matrix
  // whose eigenvectors they are (rank x rank); the pair coefficients of the
  // noise projectors (pairs x batch); per slot the band sum of the normalised
  // pseudo-spectrum (azimuths).
  std::vector<std::vector<Eigen::MatrixXcf>> music_vectors_;
  // The eigenproblem in double, in two steps: the Hermitian matrix to a real
  // tridiagonal one (Householder, Q: hermitian_tridiagonal.h), whose
  // eigenvectors Z are real; the matrix's are Q Z. Eigen's one-step solver
  // applies every QL rotation to the complex Q instead (a tenth of MUSIC's
  // time more). Per bin of the slot being solved, Q (as its reflectors) and
  // Z are kept until the subspace size is known, and then only the signal
  // subspace's columns of Q Z are formed: K of rank (a fifth of the work for
  // K = 2 of 10).
  Eigen::MatrixXcd music_covariance_, music_top_;
  Eigen::MatrixXcf music_projected_;
  std::vector<HermitianTridiagonal> music_tridiagonals_;  // per bin
  std::vector<Eigen::MatrixXd> music_z_;                  // per bin, ascending
  Eigen::VectorXd music_diagonal_, music_subdiagonal_;
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> music_solver_;
  std::vector<double> music_mean_eigenvalues_;
  std::vector<int> music_subspace_;
  ColMatrixXf music_c_re_, music_c_im_;
  ColMatrixXf music_a_, music_b_;   // steering rows x batch: a scan's column contiguous
  Eigen::MatrixXcf music_w_;         // Q x Q: U_s U_s^H of one bin and scan
  std::vector<float> music_den_;     // azimuths: 1 / (a^H P a) of one bin and scan
  std::vector<std::vector<double>> music_sum_;
  std::vector<int64_t> first_sample_, end_sample_;  // per slot
  RowMatrixXf half_a_, half_b_;  // steering rows x batch: cos . Re c, sin . Im c
};

}  // namespace sonomap::doa
