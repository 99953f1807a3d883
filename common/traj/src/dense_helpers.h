#pragma once

// Small allocation-free dense helpers shared by the traj sources (private to gps::traj).

#include <Eigen/Core>

namespace gps::traj::internal {

/// m ← ½(m + mᵀ) in place, entry by entry (no temporary, so safe on blocks of larger matrices).
inline void SymmetrizeInPlace(Eigen::Ref<Eigen::MatrixXd> m) {
  for (Eigen::Index j = 0; j < m.cols(); ++j) {
    for (Eigen::Index i = 0; i < j; ++i) {
      const double mean = 0.5 * (m(i, j) + m(j, i));
      m(i, j) = mean;
      m(j, i) = mean;
    }
  }
}

/// xᵀ A x without forming A x (no temporary).
inline double QuadraticForm(const Eigen::Ref<const Eigen::MatrixXd>& A,
                            const Eigen::Ref<const Eigen::VectorXd>& x) {
  double sum = 0.0;
  for (Eigen::Index j = 0; j < x.size(); ++j) sum += x(j) * A.col(j).dot(x);
  return sum;
}

/// tr(A B) for symmetric A, B, as Σ_ij A_ij B_ij (no product matrix).
inline double TraceOfSymmetricProduct(const Eigen::Ref<const Eigen::MatrixXd>& A,
                                      const Eigen::Ref<const Eigen::MatrixXd>& B) {
  return A.cwiseProduct(B).sum();
}

}  // namespace gps::traj::internal
