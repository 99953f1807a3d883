// The policy network's kernels, compiled once per compute level (mlp_kernels.h). Included only by
// mlp_kernels_<level>.cc, after it has defined
//   GPS_MLP_LEVEL            the level's namespace name (baseline, x86_64_v3, x86_64_v4),
//   GPS_MLP_LEVEL_BASELINE   1 for the baseline copy, 0 otherwise,
// and renamed the Eigen namespace (#define Eigen gps_eigen_<level>) before any include.
//
// The baseline copy is the network code as it was before levels existed, operation for operation,
// so its results are bit-identical to it. The other levels differ where the baseline's result
// would depend on where a buffer the caller owns happens to lie in memory once vectors are wider
// than the 16 bytes every heap block is aligned to: Eigen peels the first unaligned elements of a
// vectorised loop off to scalar code, and a scalar step rounds differently from a vector step
// when it is a reduction (rowwise().sum() adds four columns pairwise per vector, one by one per
// scalar) or a transcendental (std::exp against Eigen's vector exp). So at those levels
//  * the bias gradient is a column-by-column sum (the same additions in the same order in every
//    lane), and
//  * every buffer the kernels reduce into or apply exp to is the workspace's, aligned to 64 bytes;
//  * Eigen's GEMM depth blocking is fixed (Prepare) instead of derived from the L1 size of the
//    machine, which would change the order of the sums between CPUs of one level (kc < 200 for
//    AVX-512 at a 32 KiB L1).
// Element-wise +, ×, ÷ and √ are correctly rounded in both paths (and the level objects are
// compiled with -ffp-contract=off, so the compiler fuses nothing behind Eigen's back).

#ifndef GPS_MLP_LEVEL
#error "mlp_kernels_impl.h is included only by mlp_kernels_<level>.cc"
#endif

#include <algorithm>

#include <Eigen/Core>

#include "mlp_kernels.h"

namespace gps::policy::kernels::GPS_MLP_LEVEL {
namespace {

using ConstMatrixMap = Eigen::Map<const Eigen::MatrixXd>;
using MatrixMap = Eigen::Map<Eigen::MatrixXd>;
using ConstVectorMap = Eigen::Map<const Eigen::VectorXd>;
using VectorMap = Eigen::Map<Eigen::VectorXd>;
using StridedConstMap = Eigen::Map<const Eigen::MatrixXd, 0, Eigen::OuterStride<>>;
using StridedMap = Eigen::Map<Eigen::MatrixXd, 0, Eigen::OuterStride<>>;

// dst = lhs · rhs (noalias) without heap allocation. Eigen's blocked GEMM packs an (mc × kc) panel
// of lhs and a (kc × nc) panel of rhs, with mc ≤ m, kc ≤ k, nc ≤ n; panels above
// EIGEN_STACK_ALLOCATION_LIMIT bytes go to the heap (e.g. 100 × 200 doubles = 160 KB). Tiling the
// product so that m_tile·k and k·n_tile stay at or below half that limit keeps both panels on the
// stack on every machine, whatever cache sizes Eigen's blocking heuristic sees.
template <typename Dst, typename Lhs, typename Rhs>
void ProductWithoutHeap(Dst&& dst, const Lhs& lhs, const Rhs& rhs) {
  constexpr Eigen::Index kMaxPanel = EIGEN_STACK_ALLOCATION_LIMIT / sizeof(double) / 2;
  const Eigen::Index m = lhs.rows(), k = lhs.cols(), n = rhs.cols();
  const Eigen::Index tile = std::max<Eigen::Index>(1, kMaxPanel / std::max<Eigen::Index>(k, 1));
  for (Eigen::Index j = 0; j < n; j += tile) {
    const Eigen::Index cols = std::min(tile, n - j);
    for (Eigen::Index i = 0; i < m; i += tile) {
      const Eigen::Index rows = std::min(tile, m - i);
      dst.block(i, j, rows, cols).noalias() = lhs.middleRows(i, rows) * rhs.middleCols(j, cols);
    }
  }
}

int Rows(const Network& net, int l) { return net.layer_sizes[l + 1]; }
int Cols(const Network& net, int l) { return net.layer_sizes[l]; }
const double* Weights(const Network& net, int l) { return net.theta + net.weight_offsets[l]; }
long BiasOffset(const Network& net, int l) {
  return net.weight_offsets[l] + static_cast<long>(Rows(net, l)) * Cols(net, l);
}

}  // namespace

void Prepare() {
#if !GPS_MLP_LEVEL_BASELINE
  // Depth blocking kc ≥ 200 (the widest layer) at every level: the GEMMs then add each product's
  // k terms in one run, in the same order on every CPU. Only this level's (renamed) Eigen sees
  // these sizes. A function-local static: thread-safe, once.
  static const bool prepared = [] {
    Eigen::setCpuCacheSizes(64 * 1024, 1024 * 1024, 8 * 1024 * 1024);
    return true;
  }();
  (void)prepared;
#endif
}

void Forward(const Network& net, const double* inputs, long input_stride, const Batch& batch) {
  const int b = batch.batch;
  MatrixMap(batch.activations[0], Cols(net, 0), b) =
      StridedConstMap(inputs, Cols(net, 0), b, Eigen::OuterStride<>(input_stride));
  for (int l = 0; l < net.num_layers; ++l) {
    const int rows = Rows(net, l), cols = Cols(net, l);
    const ConstMatrixMap W(Weights(net, l), rows, cols);
    const ConstVectorMap bias(net.theta + BiasOffset(net, l), rows);
    MatrixMap Z(batch.activations[l + 1], rows, b);
    ProductWithoutHeap(Z, W, ConstMatrixMap(batch.activations[l], cols, b));
    Z.colwise() += bias;
    if (l + 1 < net.num_layers) {
      // ELU(z) = z for z > 0, e^z − 1 otherwise, branch-free. exp (vectorised by Eigen) rather
      // than expm1 (scalar libm, ~40% of a training step): the absolute error of e^z − 1 near
      // z = 0 is ~1 ulp of 1, which is all that matters in a sum with other O(1) terms.
      Z.array() = Z.array().max(0.0) + (Z.array().min(0.0).exp() - 1.0);
    }
  }
}

void Backward(const Network& net, const double* output_gradient, long gradient_stride,
              const Batch& batch, double* gradient) {
  const int b = batch.batch, L = net.num_layers;
  MatrixMap(batch.deltas[L - 1], Rows(net, L - 1), b) =
      StridedConstMap(output_gradient, Rows(net, L - 1), b, Eigen::OuterStride<>(gradient_stride));
  for (int l = L - 1; l >= 0; --l) {
    const int rows = Rows(net, l), cols = Cols(net, l);
    const MatrixMap delta(batch.deltas[l], rows, b);
    const MatrixMap input(batch.activations[l], cols, b);
    MatrixMap dW(gradient + net.weight_offsets[l], rows, cols);
    VectorMap db(gradient + BiasOffset(net, l), rows);
    ProductWithoutHeap(dW, delta, input.transpose());
#if GPS_MLP_LEVEL_BASELINE
    db.noalias() = delta.rowwise().sum();
#else
    // Column by column: every lane adds the batch in the same order, wherever db lies.
    db = delta.col(0);
    for (int j = 1; j < b; ++j) db += delta.col(j);
#endif
    if (l > 0) {
      const ConstMatrixMap W(Weights(net, l), rows, cols);
      MatrixMap previous(batch.deltas[l - 1], cols, b);
      ProductWithoutHeap(previous, W.transpose(), delta);
      // ELU'(z) = 1 for z > 0 and e^z = ELU(z) + 1 otherwise, i.e. 1 + min(ELU(z), 0).
      previous.array() *= input.array().min(0.0) + 1.0;
    }
  }
}

void InputGradient(const Network& net, const Batch& batch, double* out, long out_stride) {
  const ConstMatrixMap W0(net.theta, Rows(net, 0), Cols(net, 0));
  StridedMap result(out, Cols(net, 0), batch.batch, Eigen::OuterStride<>(out_stride));
  ProductWithoutHeap(result, W0.transpose(),
                     ConstMatrixMap(batch.deltas[0], Rows(net, 0), batch.batch));
}

void AdamUpdate(long n, double beta1, double beta2, double step, double epsilon,
                const double* gradient, double* m_data, double* v_data, double* theta) {
  // In L1-sized chunks: Eigen's array ops vectorise sqrt and the division (a plain loop calling
  // std::sqrt does not, because of errno), and the chunking keeps m, v, g and θ in cache between
  // the three statements instead of streaming the 23k-element vectors three times.
  constexpr long kChunk = 512;
  for (long start = 0; start < n; start += kChunk) {
    const long len = std::min(kChunk, n - start);
    auto m = VectorMap(m_data + start, len).array();
    auto v = VectorMap(v_data + start, len).array();
    const auto g = ConstVectorMap(gradient + start, len).array();
    m = beta1 * m + (1.0 - beta1) * g;
    v = beta2 * v + (1.0 - beta2) * g.square();
    VectorMap(theta + start, len).array() -= step * m / (v.sqrt() + epsilon);
  }
}

}  // namespace gps::policy::kernels::GPS_MLP_LEVEL
