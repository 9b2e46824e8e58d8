#include "robot_agent/doa/harmonic_steering.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <mutex>
#include <numeric>

#include "common/fftw_planner.h"

namespace sonomap::doa {

namespace {

// Harmonics of one parity taken together in one product: each block reads
// the columns its lowest harmonic needs (the others' are zeros there).
constexpr int kHarmonicsPerBlock = 8;

}  // namespace

HarmonicSteering::HarmonicSteering(int azimuths, int columns) : azimuths_(azimuths), columns_(columns) {}

HarmonicSteering::~HarmonicSteering() {
  std::lock_guard<std::mutex> lock(FftwPlannerMutex());
  if (inverse_ != nullptr) fftwf_destroy_plan(inverse_);
  fftwf_free(spectrum_);
  fftwf_free(signal_);
}

std::vector<HarmonicSteering::Series> HarmonicSteering::ColumnSeries(const DoaOptions& options) {
  const int n = options.processing.azimuths;
  const int q = static_cast<int>(options.array.microphones.size());
  std::vector<std::pair<int, int>> pairs;
  for (int a = 0; a < q; ++a)
    for (int b = a + 1; b < q; ++b) pairs.emplace_back(a, b);
  const int bins = options.bins();
  const int columns = static_cast<int>(pairs.size()) * bins;
  const double bin_hz = options.array.sample_rate_hz / options.window_samples();

  // Per column, its coefficients of harmonics 0..M_col: C's for even m, S's
  // for odd m. One pair's bins at a time, as a batch of complex FFTs over
  // the azimuths of z = C + jS (double).
  std::vector<Series> coefficients(static_cast<size_t>(columns));
  std::vector<std::complex<double>> z(static_cast<size_t>(n) * static_cast<size_t>(bins));
  fftw_plan forward;
  {
    std::lock_guard<std::mutex> lock(FftwPlannerMutex());
    auto* data = reinterpret_cast<fftw_complex*>(z.data());
    forward = fftw_plan_many_dft(1, &n, bins, data, nullptr, 1, n, data, nullptr, 1, n, FFTW_FORWARD, FFTW_ESTIMATE);
  }
  const double allowed = kTruncation * kTruncation;
  for (size_t p = 0; p < pairs.size(); ++p) {
    const Eigen::Vector2d d = (options.array.microphones[static_cast<size_t>(pairs[p].first)] -
                               options.array.microphones[static_cast<size_t>(pairs[p].second)]).head<2>();
    for (int i = 0; i < n; ++i) {
      const double theta = 2.0 * M_PI * i / n;
      const double tau = d.dot(Eigen::Vector2d(std::cos(theta), std::sin(theta))) / options.processing.speed_of_sound;
      // The same rotation as steering.h's table, so both are the same samples.
      std::complex<double> w = std::polar(2.0, 2.0 * M_PI * options.bin_min() * bin_hz * tau);
      const std::complex<double> step = std::polar(1.0, 2.0 * M_PI * bin_hz * tau);
      for (int k = 0; k < bins; ++k, w *= step) z[static_cast<size_t>(k) * n + static_cast<size_t>(i)] = w;
    }
    fftw_execute(forward);
    for (int k = 0; k < bins; ++k) {
      const std::complex<double>* spectrum = z.data() + static_cast<size_t>(k) * n;
      const auto at = [&](int m) { return spectrum[((m % n) + n) % n] / static_cast<double>(n); };
      double total = 0;
      for (int m = 0; m < n; ++m) total += std::norm(at(m));
      // The fewest harmonics whose series leaves out at most `allowed` of the energy.
      int highest = n / 2;
      double dropped = 0;
      while (highest > 0) {
        const double add = std::norm(at(highest)) + (n - highest != highest ? std::norm(at(-highest)) : 0.0);
        if (dropped + add > allowed * total) break;
        dropped += add;
        --highest;
      }
      auto& c = coefficients[p * static_cast<size_t>(bins) + static_cast<size_t>(k)];
      c.resize(static_cast<size_t>(highest) + 1);
      for (int m = 0; m <= highest; ++m) {
        const std::complex<double> plus = at(m), minus = std::conj(at(-m));
        c[static_cast<size_t>(m)] = m % 2 == 0 ? 0.5 * (plus + minus) : (plus - minus) / std::complex<double>(0, 2);
      }
    }
  }
  std::lock_guard<std::mutex> lock(FftwPlannerMutex());
  fftw_destroy_plan(forward);
  return coefficients;
}

std::unique_ptr<HarmonicSteering> HarmonicSteering::Create(const DoaOptions& options, int batch) {
  if (options.processing.azimuths % 2 != 0) return nullptr;
  const std::vector<Series> series = ColumnSeries(options);
  std::vector<const Series*> columns;
  for (const Series& column : series) columns.push_back(&column);
  return FromSeries(columns, options.processing.azimuths, batch);
}

std::vector<std::unique_ptr<HarmonicSteering>> HarmonicSteering::CreatePerBin(const DoaOptions& options, int batch) {
  std::vector<std::unique_ptr<HarmonicSteering>> per_bin;
  if (options.processing.azimuths % 2 != 0) return per_bin;
  const std::vector<Series> series = ColumnSeries(options);
  const int bins = options.bins();
  const int pairs = static_cast<int>(series.size()) / bins;
  for (int k = 0; k < bins; ++k) {
    std::vector<const Series*> columns;
    for (int p = 0; p < pairs; ++p) columns.push_back(&series[static_cast<size_t>(p * bins + k)]);
    per_bin.push_back(FromSeries(columns, options.processing.azimuths, batch));
    if (per_bin.back() == nullptr) return {};
  }
  return per_bin;
}

std::unique_ptr<HarmonicSteering> HarmonicSteering::FromSeries(const std::vector<const Series*>& coefficients, int n,
                                                               int batch) {
  const int columns = static_cast<int>(coefficients.size());
  auto steering = std::unique_ptr<HarmonicSteering>(new HarmonicSteering(n, columns));
  HarmonicSteering& h = *steering;
  h.order_.resize(static_cast<size_t>(columns));
  std::iota(h.order_.begin(), h.order_.end(), 0);
  const auto highest_of = [&](int col) { return static_cast<int>(coefficients[static_cast<size_t>(col)]->size()) - 1; };
  std::stable_sort(h.order_.begin(), h.order_.end(), [&](int a, int b) { return highest_of(a) > highest_of(b); });
  h.highest_harmonic_ = highest_of(h.order_.front());
  // needing[m]: how many columns (a prefix of order_) need harmonic m.
  std::vector<int> needing(static_cast<size_t>(h.highest_harmonic_) + 1, 0);
  for (int col = 0; col < columns; ++col) ++needing[static_cast<size_t>(highest_of(col))];
  for (int m = h.highest_harmonic_ - 1; m >= 0; --m) needing[static_cast<size_t>(m)] += needing[static_cast<size_t>(m) + 1];

  const int even = h.highest_harmonic_ / 2 + 1, odd = (h.highest_harmonic_ + 1) / 2;
  h.even_ = RowMatrixXf::Zero(2 * even, columns);
  h.odd_ = RowMatrixXf::Zero(2 * odd, columns);
  for (int j = 0; j < columns; ++j) {
    const Series& c = *coefficients[static_cast<size_t>(h.order_[static_cast<size_t>(j)])];
    for (int m = 0; m < static_cast<int>(c.size()); ++m) {
      RowMatrixXf& table = m % 2 == 0 ? h.even_ : h.odd_;
      const int row = 2 * (m / 2);
      table(row, j) = static_cast<float>(c[static_cast<size_t>(m)].real());
      table(row + 1, j) = static_cast<float>(c[static_cast<size_t>(m)].imag());
    }
  }
  const auto blocks = [&](int harmonics, int parity, std::vector<Block>& out) {
    for (int first = 0; first < harmonics; first += kHarmonicsPerBlock) {
      const int count = std::min(kHarmonicsPerBlock, harmonics - first);
      const Block block{2 * first, 2 * count, needing[static_cast<size_t>(2 * first + parity)]};
      out.push_back(block);
      h.multiply_adds_ += static_cast<double>(block.rows) * block.columns;
    }
  };
  blocks(even, 0, h.even_blocks_);
  blocks(odd, 1, h.odd_blocks_);
  if (h.multiply_adds_ >= 0.8 * h.direct_multiply_adds()) return nullptr;

  h.gathered_re_.resize(columns, batch);
  h.gathered_im_.resize(columns, batch);
  h.even_out_.resize(2 * even, batch);
  h.odd_out_.resize(2 * odd, batch);
  h.powers_.resize(n, batch);
  std::lock_guard<std::mutex> lock(FftwPlannerMutex());
  h.spectrum_ = fftwf_alloc_complex(static_cast<size_t>(n / 2 + 1));
  h.signal_ = fftwf_alloc_real(static_cast<size_t>(n));
  // FFTW_ESTIMATE: the same plan, hence the same numbers, on every run.
  h.inverse_ = fftwf_plan_dft_c2r_1d(n, h.spectrum_, h.signal_, FFTW_ESTIMATE);
  return steering;
}

void HarmonicSteering::Product(const Eigen::MatrixXf& input, const RowMatrixXf& table, const std::vector<Block>& blocks,
                               Eigen::MatrixXf& out, int count) const {
  for (const Block& b : blocks)
    out.block(b.first_row, 0, b.rows, count).noalias() =
        table.block(b.first_row, 0, b.rows, b.columns) * input.block(0, 0, b.columns, count);
}

void HarmonicSteering::Evaluate(const Eigen::MatrixXf& re, const Eigen::MatrixXf& im, int count) {
  for (int s = 0; s < count; ++s) {
    const float* from_re = re.col(s).data();
    const float* from_im = im.col(s).data();
    float* to_re = gathered_re_.col(s).data();
    float* to_im = gathered_im_.col(s).data();
    for (int j = 0; j < columns_; ++j) {
      to_re[j] = from_re[order_[static_cast<size_t>(j)]];
      to_im[j] = from_im[order_[static_cast<size_t>(j)]];
    }
  }
  Product(gathered_re_, even_, even_blocks_, even_out_, count);
  Product(gathered_im_, odd_, odd_blocks_, odd_out_, count);
  for (int s = 0; s < count; ++s) {
    std::fill(&spectrum_[0][0], &spectrum_[0][0] + 2 * (azimuths_ / 2 + 1), 0.0f);
    for (int row = 0; row < even_out_.rows(); row += 2) {
      spectrum_[row][0] = even_out_(row, s);  // harmonic 2 * (row / 2) = row
      spectrum_[row][1] = even_out_(row + 1, s);
    }
    for (int row = 0; row < odd_out_.rows(); row += 2) {
      spectrum_[row + 1][0] = odd_out_(row, s);  // harmonic row + 1
      spectrum_[row + 1][1] = odd_out_(row + 1, s);
    }
    fftwf_execute(inverse_);
    std::copy(signal_, signal_ + azimuths_, powers_.col(s).data());
  }
}

}  // namespace sonomap::doa
