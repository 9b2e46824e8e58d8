#pragma once
// A Hermitian matrix reduced to real symmetric tridiagonal form by
// Householder reflectors, A = Q T Q^H (LAPACK's zhetd2, lower triangle),
// for MUSIC's small per-bin matrices (rank x rank, rank = min(Q, L): 10
// for 16 microphones and scans of 10 frames). It does what
// Eigen::Tridiagonalization does, in plain loops: at these sizes Eigen's
// general machinery (blocks, packed products) cost MUSIC a tenth of its time.
//
// Q = H_0 H_1 ... H_{n-2}, H_k = I - tau_k v_k v_k^H with v_k zero above row
// k + 1 and 1 there; T's diagonal and subdiagonal are real (each reflector
// leaves a real beta below the diagonal). An eigenvector z of T gives Q z of
// A. Sized once: Compute and ApplyQ allocate nothing.

#include <Eigen/Core>
#include <complex>

namespace sonomap::doa {

class HermitianTridiagonal {
 public:
  explicit HermitianTridiagonal(int n = 0);

  // Reduces `a` (n x n, Hermitian; both triangles read and must agree).
  void Compute(const Eigen::MatrixXcd& a);
  const Eigen::VectorXd& diagonal() const { return diagonal_; }        // n
  const Eigen::VectorXd& subdiagonal() const { return subdiagonal_; }  // n - 1
  // y <- Q y, column by column (y: n x m).
  void ApplyQ(Eigen::Ref<Eigen::MatrixXcd> y) const;

 private:
  int n_;
  Eigen::MatrixXcd work_;  // the trailing block being reduced; below the subdiagonal, the v_k
  Eigen::VectorXcd tau_, p_;
  Eigen::VectorXd diagonal_, subdiagonal_;
};

}  // namespace sonomap::doa
