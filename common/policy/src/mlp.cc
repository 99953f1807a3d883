#include "gps/policy/mlp.h"

#include <algorithm>
#include <cmath>
#include <new>
#include <utility>

#include "gps/base/check.h"
#include "mlp_kernels.h"

namespace gps::policy {
namespace {

using MatrixMap = Eigen::Map<Eigen::MatrixXd>;
using VectorMap = Eigen::Map<Eigen::VectorXd>;

// One level's kernels (mlp_kernels.h).
struct LevelKernels {
  void (*prepare)();
  void (*forward)(const kernels::Network&, const double*, long, const kernels::Batch&);
  void (*backward)(const kernels::Network&, const double*, long, const kernels::Batch&, double*);
  void (*input_gradient)(const kernels::Network&, const kernels::Batch&, double*, long);
  void (*adam_update)(long, double, double, double, double, const double*, double*, double*,
                      double*);
};

#define GPS_LEVEL_KERNELS(level)                                                   \
  LevelKernels {                                                                   \
    &kernels::level::Prepare, &kernels::level::Forward, &kernels::level::Backward, \
        &kernels::level::InputGradient, &kernels::level::AdamUpdate                \
  }

const LevelKernels& KernelsFor(ComputeLevel level) {
  static const LevelKernels baseline = GPS_LEVEL_KERNELS(baseline);
#if defined(GPS_POLICY_X86_LEVELS)
  static const LevelKernels v3 = GPS_LEVEL_KERNELS(x86_64_v3);
  static const LevelKernels v4 = GPS_LEVEL_KERNELS(x86_64_v4);
  if (level == ComputeLevel::kX86_64_v3) return v3;
  if (level == ComputeLevel::kX86_64_v4) return v4;
#endif
  // SetComputeLevel admits no other level on this build.
  GPS_DEMAND(level == ComputeLevel::kBaseline);
  return baseline;
}
#undef GPS_LEVEL_KERNELS

constexpr std::size_t kAlignment = 64;
constexpr std::size_t kAlignedDoubles = kAlignment / sizeof(double);

std::size_t RoundUp(std::size_t n) {
  return (n + kAlignedDoubles - 1) / kAlignedDoubles * kAlignedDoubles;
}

}  // namespace

void MlpWorkspace::AlignedFree::operator()(double* p) const {
  ::operator delete[](p, std::align_val_t{kAlignment});
}

void MlpWorkspace::Allocate() {
  const int L = static_cast<int>(rows_.size()) - 1;
  storage_size_ = 0;
  for (int l = 0; l <= L; ++l) storage_size_ += RoundUp(std::size_t(rows_[l]) * max_batch_);
  for (int l = 1; l <= L; ++l) storage_size_ += RoundUp(std::size_t(rows_[l]) * max_batch_);
  storage_.reset(static_cast<double*>(
      ::operator new[](storage_size_ * sizeof(double), std::align_val_t{kAlignment})));
  std::fill(storage_.get(), storage_.get() + storage_size_, 0.0);
  activations_.clear();
  deltas_.clear();
  double* next = storage_.get();
  for (int l = 0; l <= L; ++l) {
    activations_.push_back(next);
    next += RoundUp(std::size_t(rows_[l]) * max_batch_);
  }
  for (int l = 1; l <= L; ++l) {
    deltas_.push_back(next);
    next += RoundUp(std::size_t(rows_[l]) * max_batch_);
  }
}

MlpWorkspace::MlpWorkspace(const MlpWorkspace& other) { *this = other; }

MlpWorkspace& MlpWorkspace::operator=(const MlpWorkspace& other) {
  if (this == &other) return *this;
  max_batch_ = other.max_batch_;
  batch_ = other.batch_;
  rows_ = other.rows_;
  storage_.reset();
  storage_size_ = 0;
  activations_.clear();
  deltas_.clear();
  if (other.storage_ != nullptr) {
    Allocate();
    std::copy(other.storage_.get(), other.storage_.get() + storage_size_, storage_.get());
  }
  return *this;
}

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
  ws.rows_ = layer_sizes_;
  ws.Allocate();
  return ws;
}

Status Mlp::SetComputeLevel(ComputeLevel level) {
  if (Status status = CheckComputeLevel(level); !status.ok()) return status;
  KernelsFor(level).prepare();
  level_ = level;
  return Status::Ok();
}

namespace {

kernels::Network NetworkView(const std::vector<int>& sizes, const std::vector<int>& offsets,
                             const Eigen::VectorXd& theta) {
  return kernels::Network{sizes.data(), offsets.data(), static_cast<int>(sizes.size()) - 1,
                          theta.data()};
}

}  // namespace

void Mlp::Forward(const Eigen::Ref<const Eigen::MatrixXd>& inputs, MlpWorkspace& ws) const {
  const int batch = static_cast<int>(inputs.cols());
  GPS_DEMAND(inputs.rows() == input_size());
  GPS_DEMAND(batch >= 1 && batch <= ws.max_batch_);
  GPS_DEMAND(ws.rows_ == layer_sizes_);
  ws.batch_ = batch;
  const kernels::Batch view{ws.activations_.data(), ws.deltas_.data(), batch};
  KernelsFor(level_).forward(NetworkView(layer_sizes_, offsets_, parameters_), inputs.data(),
                             static_cast<long>(inputs.outerStride()), view);
}

void Mlp::BackwardImpl(const Eigen::Ref<const Eigen::MatrixXd>& output_gradient, MlpWorkspace& ws,
                       Eigen::Ref<Eigen::VectorXd> gradient) const {
  const int batch = ws.batch_;
  GPS_DEMAND(output_gradient.rows() == output_size() && output_gradient.cols() == batch);
  GPS_DEMAND(gradient.size() == num_parameters());
  GPS_DEMAND(ws.rows_ == layer_sizes_);
  const kernels::Batch view{ws.activations_.data(), ws.deltas_.data(), batch};
  KernelsFor(level_).backward(
      NetworkView(layer_sizes_, offsets_, parameters_), output_gradient.data(),
      static_cast<long>(output_gradient.outerStride()), view, gradient.data());
}

void Mlp::AdamUpdate(const Eigen::Ref<const Eigen::VectorXd>& gradient, double beta1, double beta2,
                     double step, double epsilon, Eigen::Ref<Eigen::VectorXd> m,
                     Eigen::Ref<Eigen::VectorXd> v) {
  GPS_DEMAND(gradient.size() == num_parameters() && m.size() == num_parameters() &&
             v.size() == num_parameters());
  KernelsFor(level_).adam_update(num_parameters(), beta1, beta2, step, epsilon, gradient.data(),
                                 m.data(), v.data(), parameters_.data());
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
  const kernels::Batch view{ws.activations_.data(), ws.deltas_.data(), ws.batch_};
  KernelsFor(level_).input_gradient(NetworkView(layer_sizes_, offsets_, parameters_), view,
                                    input_gradient.data(),
                                    static_cast<long>(input_gradient.outerStride()));
}

}  // namespace gps::policy
