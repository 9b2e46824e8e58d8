#pragma once
// Far-field steering for any array geometry, azimuth only (array plane =
// the robot's horizontal plane; microphone heights may differ and do not
// matter for horizontal arrivals), precomputed once per geometry and band.
//
// For microphones q < r (a pair p), the time difference of arrival from
// azimuth theta is tau_p(theta) = (m_q - m_r) . u(theta) / c with u the unit
// vector toward the source: a plane wave from theta reaches m_q tau_p earlier
// than m_r. For a cross-spectrum R_p(f) = X_q(f) conj(X_r(f)), the pair part
// of the delay-and-sum power (Hermitian symmetry: pairs q < r only, the r > q
// half is the conjugate) is
//   sum_f sum_p 2 Re(R_p(f) exp(-j 2 pi f tau_p(theta)))
//     = cos_table.row(theta) . Re c + sin_table.row(theta) . Im c,
// tables of 2 cos(2 pi f tau_p) and 2 sin(2 pi f tau_p) and c the
// cross-spectra in the same column order: pair-major (column p * F + f, for
// accumulating cross-spectra bin after bin of one pair) or bin-major (column
// f * P + p, for per-bin products as MUSIC needs), F bins and P pairs.
// Far field: tau_p(theta + pi) = -tau_p(theta), so with an even number of
// azimuths the tables hold only the first half: the second half's cosines are
// the same and its sines change sign (A + B for theta, A - B for theta + pi).

#include <Eigen/Core>
#include <utility>
#include <vector>

#include "robot_agent/doa/doa_options.h"

namespace sonomap::doa {

using RowMatrixXf = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

class SteeringTable {
 public:
  enum class Layout { kPairMajor, kBinMajor };
  SteeringTable(const DoaOptions& options, Layout layout);
  Layout layout() const { return layout_; }
  int column(int bin, int pair) const { return layout_ == Layout::kPairMajor ? pair * bins_ + bin : bin * pairs() + pair; }

  int azimuths() const { return azimuths_; }
  // Rows held: azimuths / 2 when antipodal(), else all.
  int rows() const { return static_cast<int>(cos_.rows()); }
  bool antipodal() const { return rows() != azimuths_; }
  int bins() const { return bins_; }
  int pairs() const { return static_cast<int>(pairs_.size()); }
  const std::vector<std::pair<int, int>>& pair_indices() const { return pairs_; }
  double azimuth(int i) const { return 2.0 * M_PI * i / azimuths(); }  // radians, robot frame
  // rows() x (pairs * bins), see the header comment.
  const RowMatrixXf& cos_table() const { return cos_; }
  const RowMatrixXf& sin_table() const { return sin_; }
  // One bin's columns: rows() x pairs (bin-major layout only).
  auto cos_block(int bin) const { return cos_.middleCols(pairs() * bin, pairs()); }
  auto sin_block(int bin) const { return sin_.middleCols(pairs() * bin, pairs()); }

  // Combines the half products A = cos . Re c and B = sin . Im c (rows() x
  // n) plus `offset` into the powers of every azimuth: out(i, s).
  template <typename Out>
  void Combine(const RowMatrixXf& a, const RowMatrixXf& b, int column, double offset, Out&& out) const {
    const int half = rows();
    for (int i = 0; i < half; ++i) {
      out(i, offset + a(i, column) + b(i, column));
      if (antipodal()) out(i + half, offset + a(i, column) - b(i, column));
    }
  }

 private:
  Layout layout_;
  int azimuths_;
  int bins_;
  std::vector<std::pair<int, int>> pairs_;
  RowMatrixXf cos_, sin_;
};

}  // namespace sonomap::doa
