// The GMM's dense kernels, compiled once per compute level above the baseline (gmm_kernels.h).
// Included only by gmm_kernels_<level>.cc, after it has defined GPS_GMM_LEVEL (the level's
// namespace name) and renamed the Eigen namespace (#define Eigen gps_eigen_gmm_<level>).
//
// Same bits on every CPU of a level: the triangular solve and the rank update are blocked
// products whose blocking Eigen derives from the cache sizes it detects, so those are fixed
// (Prepare) as for the network's kernels; their vector loads and stores are unaligned ones, so
// where the caller's buffers lie does not change the order of any sum.

#ifndef GPS_GMM_LEVEL
#error "gmm_kernels_impl.h is included only by gmm_kernels_<level>.cc"
#endif

#include <algorithm>

#include <Eigen/Core>

#include "gmm_kernels.h"

namespace gps::dynamics::kernels::GPS_GMM_LEVEL {
namespace {

using StridedConstMap = Eigen::Map<const Eigen::MatrixXd, 0, Eigen::OuterStride<>>;
using StridedMap = Eigen::Map<Eigen::MatrixXd, 0, Eigen::OuterStride<>>;

// Columns per call into Eigen: its packed panels stay on the stack for n ≤ 60 (as gmm.cc's own
// kColumnBlock), so the EM loop never allocates.
constexpr long kColumnBlock = 256;
// MultiplyLowerInPlace's product block: at most kMaxProductDim × 64 on the stack.
constexpr long kProductBlock = 64;
using SmallMatrix =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxProductDim, kProductBlock>;

void Prepare() {
  // Fixed blocking on every CPU (only this level's renamed Eigen sees it). Thread-safe, once.
  static const bool prepared = [] {
    Eigen::setCpuCacheSizes(64 * 1024, 1024 * 1024, 8 * 1024 * 1024);
    return true;
  }();
  (void)prepared;
}

}  // namespace

void SolveLowerInPlace(const double* lower, long ld_lower, long n, double* b, long ld_b,
                       long cols) {
  Prepare();
  const StridedConstMap L(lower, n, n, Eigen::OuterStride<>(ld_lower));
  for (long c = 0; c < cols; c += kColumnBlock) {
    StridedMap block(b + c * ld_b, n, std::min(kColumnBlock, cols - c), Eigen::OuterStride<>(ld_b));
    L.triangularView<Eigen::Lower>().solveInPlace(block);
  }
}

void InvertLower(const double* lower, long ld_lower, long n, double* out, long ld_out) {
  Prepare();
  const StridedConstMap L(lower, n, n, Eigen::OuterStride<>(ld_lower));
  StridedMap inverse(out, n, n, Eigen::OuterStride<>(ld_out));
  inverse.setIdentity();
  L.triangularView<Eigen::Lower>().solveInPlace(inverse);
}

// Forward substitution is a chain of dependent scalar steps (Eigen's triangular solve spends most
// of its time there at the GMM's sizes); with L⁻¹ computed once per factorisation, B ← L⁻¹ B is a
// triangular matrix product, which runs at the vector units' rate.
void MultiplyLowerInPlace(const double* lower, long ld_lower, long n, double* b, long ld_b,
                          long cols) {
  Prepare();
  const StridedConstMap T(lower, n, n, Eigen::OuterStride<>(ld_lower));
  SmallMatrix product(n, kProductBlock);
  for (long c = 0; c < cols; c += kProductBlock) {
    const long width = std::min(kProductBlock, cols - c);
    StridedMap block(b + c * ld_b, n, width, Eigen::OuterStride<>(ld_b));
    product.leftCols(width).noalias() = T.triangularView<Eigen::Lower>() * block;
    block = product.leftCols(width);
  }
}

void RankUpdateLower(const double* x, long ld_x, long rows, long cols, double alpha, double* s,
                     long ld_s) {
  Prepare();
  StridedMap S(s, rows, rows, Eigen::OuterStride<>(ld_s));
  for (long c = 0; c < cols; c += kColumnBlock) {
    const StridedConstMap X(x + c * ld_x, rows, std::min(kColumnBlock, cols - c),
                            Eigen::OuterStride<>(ld_x));
    S.selfadjointView<Eigen::Lower>().rankUpdate(X, alpha);
  }
}

}  // namespace gps::dynamics::kernels::GPS_GMM_LEVEL
