#include "gps/policy/mlp.h"

#include <cmath>
#include <utility>

#include "gps/base/check.h"

namespace gps::policy {
namespace {

using ConstMatrixMap = Eigen::Map<const Eigen::MatrixXd>;
using MatrixMap = Eigen::Map<Eigen::MatrixXd>;
using ConstVectorMap = Eigen::Map<const Eigen::VectorXd>;
using VectorMap = Eigen::Map<Eigen::VectorXd>;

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
    Z.noalias() = W * ws.activations_[l].leftCols(batch);
    Z.colwise() += b;
    if (l + 1 < num_layers()) {
      // ELU(z) = z for z > 0, e^z − 1 otherwise; branch-free and exact at 0 via expm1.
      Z.array() = Z.array().max(0.0) + Z.array().min(0.0).expm1();
    }
  }
}

void Mlp::BackwardImpl(const Eigen::Ref<const Eigen::MatrixXd>& output_gradient,
                       MlpWorkspace& ws, Eigen::Ref<Eigen::VectorXd> gradient) const {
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
    dW.noalias() = delta * input.transpose();
    db.noalias() = delta.rowwise().sum();
    if (l > 0) {
      const ConstMatrixMap W(parameters_.data() + weight_offset(l), rows, cols);
      auto previous = ws.deltas_[l - 1].leftCols(batch);
      previous.noalias() = W.transpose() * delta;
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
  input_gradient.noalias() = W0.transpose() * ws.deltas_[0].leftCols(ws.batch_);
}

}  // namespace gps::policy
