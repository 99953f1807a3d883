#pragma once

// A fully connected network with ELU hidden layers and a linear output layer: the mean μ_θ(x) of
// the global policy (paper III.E: 13 → 200 → 100 → 4). The model (layer sizes + one contiguous
// parameter vector θ) is separate from the per-batch scratch memory (MlpWorkspace), so one model
// serves any number of workspaces and the training loop never allocates.
//
// Batches are column-major: a batch of B inputs is an (input_size × B) matrix, one sample per
// column, so each layer is one matrix-matrix product  Z_l = W_l A_{l−1} + b_l 1ᵀ.
//
// Parameter layout in θ, layer by layer (l = 0 .. num_layers−1):
//   W_l  (size_l+1 × size_l, column-major)  then  b_l  (size_l+1).

#include <cstddef>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "gps/base/compute_level.h"
#include "gps/base/random.h"
#include "gps/base/status.h"

namespace gps::policy {

/// How the weights are drawn at initialisation (biases are always zero).
enum class MlpInit {
  /// W ~ N(0, 0.01²) for every layer: the reference code's scheme (reference `tf_network`), and the
  /// choice FromConfig fills into GlobalPolicyOptions::init (see there for the measurement behind it).
  kReferenceNormal,
  /// W ~ N(0, 2/fan_in) for layers whose output goes through an ELU (He et al. 2015), and
  /// N(0, 1/fan_in) for the linear output layer (LeCun): keeps the activation variance ≈ constant
  /// through depth, the usual choice for plain SGD on (E)LU networks.
  kHeElu,
};

class MlpWorkspace;

/// The network model: layer sizes and parameters. All evaluation methods are const.
class Mlp {
 public:
  /// REQUIRES: layer_sizes has ≥ 2 entries (input, [hidden...], output), all ≥ 1.
  /// Parameters start at zero; call Initialize().
  explicit Mlp(std::vector<int> layer_sizes);

  /// The default global-policy network 13 → 200 → 100 → 4.
  static std::vector<int> DefaultLayerSizes() { return {13, 200, 100, 4}; }

  /// Draws the weights from `stream` per `scheme`; biases zero. Same stream state → same bits.
  void Initialize(MlpInit scheme, RandomStream& stream);

  int input_size() const { return layer_sizes_.front(); }
  int output_size() const { return layer_sizes_.back(); }
  /// Number of affine layers (= hidden layers + 1).
  int num_layers() const { return static_cast<int>(layer_sizes_.size()) - 1; }
  const std::vector<int>& layer_sizes() const { return layer_sizes_; }
  /// Total number of parameters Σ_l (size_l + 1) · size_{l+1}.
  int num_parameters() const { return static_cast<int>(parameters_.size()); }

  /// θ in the layout documented at the top of this file.
  const Eigen::VectorXd& parameters() const { return parameters_; }
  Eigen::VectorXd& mutable_parameters() { return parameters_; }

  /// Offset of W_l (and of b_l = offset + rows·cols) in θ.
  int weight_offset(int layer) const { return offsets_[layer]; }
  int bias_offset(int layer) const {
    return offsets_[layer] + layer_sizes_[layer + 1] * layer_sizes_[layer];
  }

  /// Scratch memory for batches of up to `max_batch` columns.
  MlpWorkspace MakeWorkspace(int max_batch) const;

  /// The instruction-set level Forward, Backward and AdamUpdate run at (kBaseline until set).
  ComputeLevel compute_level() const { return level_; }
  /// Selects the level; an error (level unchanged) if CheckComputeLevel(level) fails, so a CPU
  /// lacking the level never runs its code.
  Status SetComputeLevel(ComputeLevel level);

  /// Forward pass for a batch of inputs (input_size × B, B ≤ workspace max_batch). The result is
  /// `ws.output()` (output_size × B); the activations stay in `ws` for Backward(). No allocation.
  void Forward(const Eigen::Ref<const Eigen::MatrixXd>& inputs, MlpWorkspace& ws) const;

  /// Backward pass after Forward() on the same workspace: given G = dLoss/dOutput
  /// (output_size × B, the B of the last Forward), writes dLoss/dθ into `gradient`
  /// (size num_parameters(), overwritten). No allocation.
  void Backward(const Eigen::Ref<const Eigen::MatrixXd>& output_gradient, MlpWorkspace& ws,
                Eigen::Ref<Eigen::VectorXd> gradient) const;

  /// As Backward(), and also writes dLoss/dInputs (input_size × B) into `input_gradient`.
  void Backward(const Eigen::Ref<const Eigen::MatrixXd>& output_gradient, MlpWorkspace& ws,
                Eigen::Ref<Eigen::VectorXd> gradient,
                Eigen::Ref<Eigen::MatrixXd> input_gradient) const;

  /// One Adam step on θ at this network's level (Kingma & Ba 2015, TF's form):
  ///   m ← β₁m + (1−β₁)g,  v ← β₂v + (1−β₂)g²,  θ ← θ − step · m / (√v + ε),
  /// with `step` the bias-corrected rate α_t. gradient, m, v: size num_parameters(). No allocation.
  void AdamUpdate(const Eigen::Ref<const Eigen::VectorXd>& gradient, double beta1, double beta2,
                  double step, double epsilon, Eigen::Ref<Eigen::VectorXd> m,
                  Eigen::Ref<Eigen::VectorXd> v);

 private:
  void BackwardImpl(const Eigen::Ref<const Eigen::MatrixXd>& output_gradient, MlpWorkspace& ws,
                    Eigen::Ref<Eigen::VectorXd> gradient) const;

  ComputeLevel level_ = ComputeLevel::kBaseline;
  std::vector<int> layer_sizes_;
  std::vector<int> offsets_;  // offset of W_l in θ
  Eigen::VectorXd parameters_;
};

/// Per-batch buffers for Mlp::Forward/Backward, sized once for `max_batch` columns. Every buffer
/// starts on a 64-byte boundary, so that vectorised loops over them split into the same scalar and
/// vector parts wherever the workspace lies (src/mlp_kernels_impl.h).
class MlpWorkspace {
 public:
  MlpWorkspace() = default;
  MlpWorkspace(const MlpWorkspace& other);
  MlpWorkspace& operator=(const MlpWorkspace& other);
  MlpWorkspace(MlpWorkspace&&) noexcept = default;
  MlpWorkspace& operator=(MlpWorkspace&&) noexcept = default;

  int max_batch() const { return max_batch_; }
  /// Columns of the last Forward().
  int batch() const { return batch_; }
  /// Network output of the last Forward() (output_size × batch()).
  Eigen::Map<const Eigen::MatrixXd> output() const {
    return Eigen::Map<const Eigen::MatrixXd>(activations_.back(), rows_.back(), batch_);
  }

 private:
  friend class Mlp;
  struct AlignedFree {
    void operator()(double* p) const;
  };
  // Allocates storage for buffers of rows_[i] × max_batch_ and points activations_ / deltas_ at it.
  void Allocate();

  int max_batch_ = 0;
  int batch_ = 0;
  // activations_[l] (rows_[l] × max_batch) = a copy of the inputs for l = 0, ELU(Z_{l−1}) for
  // hidden layers and Z_{L−1} for the output; deltas_[l] (rows_[l + 1] × max_batch) = dLoss/dZ_l.
  std::vector<int> rows_;  // layer sizes
  std::unique_ptr<double[], AlignedFree> storage_;
  std::size_t storage_size_ = 0;
  std::vector<double*> activations_;
  std::vector<double*> deltas_;
};

}  // namespace gps::policy
