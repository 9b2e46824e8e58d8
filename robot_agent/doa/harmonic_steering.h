#pragma once
// SRP's scan through the azimuthal Fourier series of its steering.
//
// The pair part of the delay-and-sum power over N azimuths (steering.h),
//   P(theta_i) = sum_col C(i, col) Re c(col) + S(i, col) Im c(col),
// with C + jS = 2 exp(j k d_p cos(theta - phi_p)) for the pair p at distance
// d_p and the bin's wavenumber k. As a function of theta each column is a
// Jacobi-Anger series, sum_m j^m J_m(k d_p) e^{j m (theta - phi_p)}, and
// J_m(x) falls faster than exponentially once m exceeds x: a column needs its
// harmonics up to about k d_p plus a few, not N / 2 rows of a table. Far
// field (tau(theta + pi) = -tau(theta)) leaves C the even harmonics only and
// S the odd ones. So
//   P_hat(m) = sum_col G(m, col) (m even ? Re c : Im c),   P = inverse FFT(P_hat),
// 2 (M_col + 1) multiply-adds per column and scan instead of N, and a table
// as many times smaller: for 16 microphones on a 0.155 m circle, 1-5 kHz and
// 360 azimuths, 5.9 times fewer (sonomap-bench-doa prints it).
//
// The coefficients are the exact DFT of the sampled table (in double), each
// column truncated where the harmonics it drops hold less than kTruncation^2
// of its energy: the scan equals the direct table's to about 1e-6 of the
// largest pair term, within float rounding of the products either way.
//
// MUSIC needs the scan of each bin apart (its pseudo-spectrum is 1 / (a^H P
// a) per bin): one series per bin over its pairs, each scan then an inverse
// FFT per bin, still several times cheaper than a bin's block of the table.
//
// Columns: SRP's in the pair-major order of steering.h (p * F + f), a bin's
// in pair order. Ownership:
// the plans and buffers are its own; not thread-safe (one per pipeline).

#include <fftw3.h>

#include <Eigen/Core>
#include <complex>
#include <memory>
#include <vector>

#include "robot_agent/doa/doa_options.h"
#include "robot_agent/doa/steering.h"

namespace sonomap::doa {

class HarmonicSteering {
 public:
  // The relative RMS error a column's truncated series may have.
  static constexpr double kTruncation = 1e-6;

  // nullptr when the series does not pay: an odd number of azimuths (no
  // far-field parity), or harmonics that would cost more than 0.8 of the
  // direct table (few azimuths against a large aperture).
  static std::unique_ptr<HarmonicSteering> Create(const DoaOptions& options, int batch);
  // MUSIC's per-bin products: one series per bin over its pairs (columns in
  // pair order), or none when any bin's would not pay.
  static std::vector<std::unique_ptr<HarmonicSteering>> CreatePerBin(const DoaOptions& options, int batch);
  ~HarmonicSteering();
  HarmonicSteering(const HarmonicSteering&) = delete;
  HarmonicSteering& operator=(const HarmonicSteering&) = delete;

  // The pair part of the first `count` scans: re and im are the summed pair
  // cross-spectra, (pairs * bins) x batch, one column per scan. Afterwards
  // pair_power(s) holds scan s's N azimuths.
  void Evaluate(const Eigen::MatrixXf& re, const Eigen::MatrixXf& im, int count);
  const float* pair_power(int slot) const { return powers_.col(slot).data(); }

  int azimuths() const { return azimuths_; }
  int highest_harmonic() const { return highest_harmonic_; }
  // Multiply-adds per scan, and the direct table's (N per column), for the bench.
  double multiply_adds() const { return multiply_adds_; }
  double direct_multiply_adds() const { return static_cast<double>(azimuths_) * static_cast<double>(columns_); }

 private:
  HarmonicSteering(int azimuths, int columns);
  using Series = std::vector<std::complex<double>>;  // one column's harmonics 0..M_col
  // Every column's series, pair-major (p * F + f), for an even grid.
  static std::vector<Series> ColumnSeries(const DoaOptions& options);
  static std::unique_ptr<HarmonicSteering> FromSeries(const std::vector<const Series*>& columns, int azimuths, int batch);
  // Rows of harmonics taken together, each with the columns any of them needs.
  struct Block {
    int first_row = 0, rows = 0, columns = 0;
  };
  void Product(const Eigen::MatrixXf& input, const RowMatrixXf& table, const std::vector<Block>& blocks,
               Eigen::MatrixXf& out, int count) const;

  const int azimuths_, columns_;
  int highest_harmonic_ = 0;
  double multiply_adds_ = 0;
  std::vector<int> order_;  // columns by descending harmonic count
  // Rows 2h and 2h + 1: real and imaginary parts of harmonic m = 2h (even)
  // or 2h + 1 (odd), over the columns in order_.
  RowMatrixXf even_, odd_;
  std::vector<Block> even_blocks_, odd_blocks_;
  Eigen::MatrixXf gathered_re_, gathered_im_;  // columns in order_ x batch
  Eigen::MatrixXf even_out_, odd_out_;         // harmonic rows x batch
  Eigen::MatrixXf powers_;                     // N x batch
  fftwf_complex* spectrum_ = nullptr;          // N / 2 + 1
  float* signal_ = nullptr;                    // N
  fftwf_plan inverse_ = nullptr;
};

}  // namespace sonomap::doa
