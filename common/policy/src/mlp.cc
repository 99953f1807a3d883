#include "gps/policy/mlp.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "gps/base/check.h"

namespace gps::policy {
namespace {

using ConstMatrixMap = Eigen::Map<const Eigen::MatrixXd>;
using MatrixMap = Eigen::Map<Eigen::MatrixXd>;
using ConstVectorMap = Eigen::Map<const Eigen::VectorXd>;
using VectorMap = Eigen::Map<Eigen::VectorXd>;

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

}  // namespace

Mlp::Mlp(std::vector<int> layer_sizes) : layer_sizes_(std::move(layer_sizes)) {
  GPS_DEMAND(layer_sizes_.size() >= 2);
  int total = 0;
  for (std::size_t l = 0; l + 1 < layer_sizes_.size(); ++l) {
    GPS_DEMAND(layer_sizes_[l] >= 1 && layer_sizes_[l + 1] >= 1);
    offsets_.push_back(total);
    total += (layer_sizes_[l] + 1) * layer_sizes_[l + 1];
  }
  parameters_ = Eigen::VectorXd::Zero(total);
}

void Mlp::Initialize(MlpInit scheme, RandomStream& stream) {
  for (int l = 0; l < num_layers(); ++l) {
    const int fan_in = layer_sizes_[l];
    const bool feeds_elu = l + 1 < num_layers();
    double stddev = 0.01;
    if (scheme == MlpInit::kHeElu) stddev = std::sqrt((feeds_elu ? 2.0 : 1.0) / fan_in);
    MatrixMap W(parameters_.data() + weight_offset(l), layer_sizes_[l + 1], fan_in);
    stream.FillNormal(W);
    W *= stddev;
    VectorMap(parameters_.data() + bias_offset(l), layer_sizes_[l + 1]).setZero();
  }
}

MlpWorkspace Mlp::MakeWorkspace(int max_batch) const {
  GPS_DEMAND(max_batch >= 1);
  MlpWorkspace ws;
  ws.max_batch_ = max_batch;
  for (int size : layer_sizes_) ws.activations_.push_back(Eigen::MatrixXd::Zero(size, max_batch));
  for (int l = 0; l < num_layers(); ++l) {
    ws.deltas_.push_back(Eigen::MatrixXd::Zero(layer_sizes_[l + 1], max_batch));
  }
  return ws;
}

void Mlp::Forward(const Eigen::Ref<const Eigen::MatrixXd>& inputs, MlpWorkspace& ws) const {
  const int batch = static_cast<int>(inputs.cols());
  GPS_DEMAND(inputs.rows() == input_size());
  GPS_DEMAND(batch >= 1 && batch <= ws.max_batch_);
  GPS_DEMAND(static_cast<int>(ws.activations_.size()) == num_layers() + 1);
  ws.batch_ = batch;
  ws.activations_[0].leftCols(batch) = inputs;
  for (int l = 0; l < num_layers(); ++l) {
    const int rows = layer_sizes_[l + 1], cols = layer_sizes_[l];
    const ConstMatrixMap W(parameters_.data() + weight_offset(l), rows, cols);
    const ConstVectorMap b(parameters_.data() + bias_offset(l), rows);
    auto Z = ws.activations_[l + 1].leftCols(batch);
    ProductWithoutHeap(Z, W, ws.activations_[l].leftCols(batch));
    Z.colwise() += b;
    if (l + 1 < num_layers()) {
      // ELU(z) = z for z > 0, e^z − 1 otherwise, branch-free. exp (vectorised by Eigen) rather
      // than expm1 (scalar libm, ~40% of a training step): the absolute error of e^z − 1 near
      // z = 0 is ~1 ulp of 1, which is all that matters in a sum with other O(1) terms.
      Z.array() = Z.array().max(0.0) + (Z.array().min(0.0).exp() - 1.0);
    }
  }
}

void Mlp::BackwardImpl(const Eigen::Ref<const Eigen::MatrixXd>& output_gradient, MlpWorkspace& ws,
                       Eigen::Ref<Eigen::VectorXd> gradient) const {
  const int batch = ws.batch_;
  GPS_DEMAND(output_gradient.rows() == output_size() && output_gradient.cols() == batch);
  GPS_DEMAND(gradient.size() == num_parameters());
  ws.deltas_.back().leftCols(batch) = output_gradient;
  for (int l = num_layers() - 1; l >= 0; --l) {
    const int rows = layer_sizes_[l + 1], cols = layer_sizes_[l];
    const auto delta = ws.deltas_[l].leftCols(batch);
    const auto input = ws.activations_[l].leftCols(batch);
    MatrixMap dW(gradient.data() + weight_offset(l), rows, cols);
    VectorMap db(gradient.data() + bias_offset(l), rows);
    ProductWithoutHeap(dW, delta, input.transpose());
    db.noalias() = delta.rowwise().sum();
    if (l > 0) {
      const ConstMatrixMap W(parameters_.data() + weight_offset(l), rows, cols);
      auto previous = ws.deltas_[l - 1].leftCols(batch);
      ProductWithoutHeap(previous, W.transpose(), delta);
      // ELU'(z) = 1 for z > 0 and e^z = ELU(z) + 1 otherwise, i.e. 1 + min(ELU(z), 0).
      previous.array() *= input.array().min(0.0) + 1.0;
    }
  }
}

void Mlp::Backward(const Eigen::Ref<const Eigen::MatrixXd>& output_gradient, MlpWorkspace& ws,
                   Eigen::Ref<Eigen::VectorXd> gradient) const {
  BackwardImpl(output_gradient, ws, gradient);
}

void Mlp::Backward(const Eigen::Ref<const Eigen::MatrixXd>& output_gradient, MlpWorkspace& ws,
                   Eigen::Ref<Eigen::VectorXd> gradient,
                   Eigen::Ref<Eigen::MatrixXd> input_gradient) const {
  BackwardImpl(output_gradient, ws, gradient);
  GPS_DEMAND(input_gradient.rows() == input_size() && input_gradient.cols() == ws.batch_);
  const ConstMatrixMap W0(parameters_.data(), layer_sizes_[1], layer_sizes_[0]);
  ProductWithoutHeap(input_gradient, W0.transpose(), ws.deltas_[0].leftCols(ws.batch_));
}

}  // namespace gps::policy
