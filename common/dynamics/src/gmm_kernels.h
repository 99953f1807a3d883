#pragma once

// The GMM's dense kernels (gmm.cc), one copy per compute level (gps/base/compute_level.h), in
// the way of the policy network's (common/policy/src/mlp_kernels.h): each copy is one translation
// unit, gmm_kernels_<level>.cc, compiled for its level with Eigen renamed to
// gps_eigen_gmm_<level>, so no template instantiation is shared between levels. Only the levels
// above the baseline exist here; the baseline runs gmm.cc's own code, so its bits are those of the
// code before levels.
//
// Column-major doubles. This header holds no inline code and no Eigen.

// The functions every level provides:
//   SolveLowerInPlace  B ← L⁻¹ B, L the lower triangle of an n × n matrix (leading dimension
//                      ld_lower), B n × cols (leading dimension ld_b), in blocks of 256 columns
//   RankUpdateLower    lower triangle of S += alpha·X Xᵀ, X rows × cols (leading dimension ld_x),
//                      S rows × rows (leading dimension ld_s), in blocks of 256 columns of X
//   InvertLower        out ← L⁻¹, n × n (lower triangular: its upper triangle is zero)
//   MultiplyLowerInPlace  B ← T B for the lower triangle T of an n × n matrix (T = L⁻¹ from
//                      InvertLower: the solve as a product), n ≤ kMaxProductDim
#define GPS_GMM_DECLARE_LEVEL_KERNELS(level)                                                      \
  namespace gps::dynamics::kernels::level {                                                       \
  void SolveLowerInPlace(const double* lower, long ld_lower, long n, double* b, long ld_b,        \
                         long cols);                                                              \
  void RankUpdateLower(const double* x, long ld_x, long rows, long cols, double alpha, double* s, \
                       long ld_s);                                                                \
  void InvertLower(const double* lower, long ld_lower, long n, double* out, long ld_out);         \
  void MultiplyLowerInPlace(const double* lower, long ld_lower, long n, double* b, long ld_b,     \
                            long cols);                                                           \
  }

namespace gps::dynamics::kernels {
// Largest n of MultiplyLowerInPlace: its product block lives on the stack (64 × 64 doubles).
constexpr long kMaxProductDim = 64;
}  // namespace gps::dynamics::kernels

#if defined(GPS_DYNAMICS_X86_LEVELS)
GPS_GMM_DECLARE_LEVEL_KERNELS(x86_64_v3)
GPS_GMM_DECLARE_LEVEL_KERNELS(x86_64_v4)
#endif
