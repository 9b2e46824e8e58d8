#include "robot_agent/doa/hermitian_tridiagonal.h"

#include <cmath>

namespace sonomap::doa {

HermitianTridiagonal::HermitianTridiagonal(int n)
    : n_(n), work_(n, n), tau_(std::max(0, n - 1)), p_(n), diagonal_(n), subdiagonal_(std::max(0, n - 1)) {}

void HermitianTridiagonal::Compute(const Eigen::MatrixXcd& a) {
  using C = std::complex<double>;
  work_ = a;
  Eigen::MatrixXcd& w = work_;
  for (int k = 0; k + 1 < n_; ++k) {
    // The reflector that takes column k below the diagonal, x = (alpha, rest),
    // to (beta, 0): LAPACK's zlarfg, beta real.
    const C alpha = w(k + 1, k);
    double rest = 0;
    for (int i = k + 2; i < n_; ++i) rest += std::norm(w(i, k));
    diagonal_(k) = w(k, k).real();
    if (rest == 0 && alpha.imag() == 0) {  // already in place: H = I
      tau_(k) = 0;
      subdiagonal_(k) = alpha.real();
      continue;
    }
    const double beta = -std::copysign(std::sqrt(std::norm(alpha) + rest), alpha.real());
    const C tau((beta - alpha.real()) / beta, -alpha.imag() / beta);
    const C to_v = 1.0 / (alpha - beta);
    for (int i = k + 2; i < n_; ++i) w(i, k) *= to_v;  // v below its leading 1
    tau_(k) = tau;
    subdiagonal_(k) = beta;
    // The trailing block B (rows and columns k + 1 ...) becomes H^H B H:
    // p = tau B v, then B -= v u^H + u v^H with u = p - (tau/2)(p^H v) v.
    const int first = k + 1;
    const auto v = [&](int i) { return i == first ? C(1) : w(i, k); };
    C p_dot_v = 0;
    for (int i = first; i < n_; ++i) {
      C sum = 0;
      for (int j = first; j < n_; ++j) sum += w(i, j) * v(j);
      p_(i) = tau * sum;
      p_dot_v += std::conj(p_(i)) * v(i);
    }
    const C half = -0.5 * tau * p_dot_v;
    for (int i = first; i < n_; ++i) p_(i) += half * v(i);
    for (int j = first; j < n_; ++j) {
      const C vj = std::conj(v(j)), pj = std::conj(p_(j));
      for (int i = first; i < n_; ++i) w(i, j) -= v(i) * pj + p_(i) * vj;
    }
  }
  if (n_ > 0) diagonal_(n_ - 1) = w(n_ - 1, n_ - 1).real();
}

void HermitianTridiagonal::ApplyQ(Eigen::Ref<Eigen::MatrixXcd> y) const {
  using C = std::complex<double>;
  // Q y = H_0 (H_1 (... H_{n-2} y)): the last reflector first.
  for (int k = n_ - 2; k >= 0; --k) {
    const C tau = tau_(k);
    if (tau == C(0)) continue;
    for (Eigen::Index c = 0; c < y.cols(); ++c) {
      C s = y(k + 1, c);
      for (int i = k + 2; i < n_; ++i) s += std::conj(work_(i, k)) * y(i, c);
      s *= tau;
      y(k + 1, c) -= s;
      for (int i = k + 2; i < n_; ++i) y(i, c) -= s * work_(i, k);
    }
  }
}

}  // namespace sonomap::doa
