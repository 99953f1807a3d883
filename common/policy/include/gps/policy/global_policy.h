#pragma once

// The MD-GPS global policy π_θ(u|x) = N(μ_θ(x), Σ_π) and its S-step (docs/algorithm.md "S-step",
// paper III.E, thesis eqs. 15 / 5.22–5.25, reference `PolicyOptTf.update`).
//
// μ_θ is an Mlp applied to normalised states x̃ = scale ⊙ x + bias; the normalisation is computed
// from the data of the first Fit() and frozen afterwards (reference `PolicyOptTf.update`). Σ_π is
// state-independent and set in closed form from the sub-policies' precisions after every Fit()
// (thesis eq. 5.25).
//
// Fit() minimises, by Adam on minibatches, the mean term of thesis eq. 15 plus weight decay:
//   L(θ) = (1/(2B)) Σ_{i∈batch} (μ*_i − μ_θ(x̃_i))ᵀ P_i (μ*_i − μ_θ(x̃_i)) + weight_decay · ½‖θ‖²,
// with μ*_i = K_t x_i + k_t the new sub-policy's mean at a sampled state and P_i = C_t⁻¹ its
// precision; the weight decay covers all parameters, biases included (reference `TfSolver`).
// The network and the Adam moments are warm-started across Fit() calls, never re-initialised
// (as in the reference, whose TF solver keeps its Adam slots across S-steps).

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "gps/base/compute_level.h"
#include "gps/base/random.h"
#include "gps/policy/mlp.h"

namespace gps::policy {

/// How Σ_π is set after each S-step (docs/reproduction.md, "the global policy's covariance").
enum class CovarianceMode {
  /// Σ_π = diag(1 / mean_i [P_i]_jj): thesis eq. 5.25 as the reference code the thesis used
  /// computes it.
  kDiagonal,
  /// Σ_π = (mean_i P_i)⁻¹, the full matrix of thesis eq. 5.25.
  kFull,
  /// Σ_π = constant_variance · I from construction on, never refitted (thesis, text before eq.
  /// 5.25: "set to a constant value in many GPS applications").
  kConstant,
  /// As kDiagonal while Fit() is asked to refit; held where the caller says (MdgpsRun: from
  /// iteration freeze_covariance_at on). The default: with kDiagonal the variance grows without
  /// bound once π_θ anchors the C-step (docs/reproduction.md).
  kFrozen,
};

/// How minibatches are drawn from the R pooled rows.
enum class ShuffleMode {
  /// Reference behaviour (`PolicyOptTf.update`): one permutation per Fit(); minibatches of B
  /// consecutive rows taken cyclically from its first ⌊R/B⌋·B entries (the remainder is unused in
  /// that Fit(); if R < B, all R rows are cycled and a minibatch repeats rows).
  kOncePerFit,
  /// A fresh permutation whenever the previous one is used up; minibatches run on across the
  /// boundary, so every row is used exactly once per epoch, no remainder is dropped, and the
  /// minibatch compositions do not repeat identically every epoch as they do with kOncePerFit.
  kEveryEpoch,
};

/// Columns per forward pass when a GlobalPolicy evaluates many states: not a setting, the size of
/// its evaluation workspace.
inline constexpr int kEvaluationChunk = 400;

/// Options of the global policy and its S-step (docs/algorithm.md "S-step"; reference
/// `policy_opt/config.py`): policy.* of proto/experiment.proto under the schema's names. No
/// defaults here: the schema holds them (mdgps::DefaultOptions().policy); a default-constructed
/// struct is all zeros and fails IsValid. `init` and `shuffle` are not settings: FromConfig fills
/// the choices below, tests and benchmarks compare the others.
struct GlobalPolicyOptions {
  std::vector<int> hidden_sizes;  ///< hidden layer widths (paper III.E), may be empty
  /// Weight initialisation. FromConfig fills the reference's N(0, 0.01²) because it trained better
  /// here (tests/policy/policy_bench.cc, 1600 rows, default sizes): after the first S-step the
  /// data loss was 0.0030 vs 0.026 with He init on a linear target, total loss lower at every one
  /// of 5 S-steps on linear and nonlinear targets. Reason: weight decay 5e-3 over all ≈23k weights
  /// makes He-scale weights cost ½·wd·‖θ‖² ≈ 1, far above the data term, so Adam first spends
  /// steps shrinking them; Adam's per-parameter step normalisation removes the vanishing-signal
  /// problem that motivates He init for SGD.
  MlpInit init{};
  double learning_rate{};  ///< Adam step size α
  double beta1{};          ///< Adam first-moment decay
  double beta2{};          ///< Adam second-moment decay
  double epsilon{};        ///< Adam ε (added to √v̂, TF convention)
  double weight_decay{};   ///< coefficient of ½‖θ‖² in the loss
  int batch_size{};        ///< B, also the 1/(2B) normaliser
  int iterations{};        ///< minibatch steps per Fit()
  CovarianceMode covariance{};
  double constant_variance{};  ///< σ² of kConstant (the thesis's initial sub-policy variance)
  int freeze_covariance_at{};  ///< kFrozen: the first iteration whose S-step holds Σ_π
  /// FromConfig: kEveryEpoch.
  ShuffleMode shuffle{};
  double observation_std_floor{};  ///< normalisation scale = 1 / max(std, observation_std_floor)
  double initial_variance{};  ///< Σ_π = initial_variance · I before the first Fit() (not kConstant)
  /// Instruction-set level of the network's kernels (gps/base/compute_level.h), from
  /// compute.level. The results depend on it; kBaseline gives the bits of the code before levels
  /// existed.
  ComputeLevel compute_level{};

  /// True if every field is in range and this CPU can run compute_level; otherwise false and, if
  /// `why` is non-null, a reason.
  bool IsValid(std::string* why) const;
};

/// The pooled S-step training set (all conditions, samples and steps): R rows.
struct PolicyTrainingSet {
  PolicyTrainingSet() = default;
  /// Zero-filled set of `rows` rows.
  PolicyTrainingSet(int dX, int dU, int rows)
      : states(Eigen::MatrixXd::Zero(dX, rows)),
        target_means(Eigen::MatrixXd::Zero(dU, rows)),
        precisions(Eigen::MatrixXd::Zero(dU, dU * rows)) {}

  int rows() const { return static_cast<int>(states.cols()); }
  int dX() const { return static_cast<int>(states.rows()); }
  int dU() const { return static_cast<int>(target_means.rows()); }
  /// P_i, the precision of row i (dU × dU, symmetric positive definite).
  Eigen::Block<Eigen::MatrixXd, Eigen::Dynamic, Eigen::Dynamic, true> precision(int i) {
    return precisions.middleCols(i * dU(), dU());
  }
  Eigen::Block<const Eigen::MatrixXd, Eigen::Dynamic, Eigen::Dynamic, true> precision(int i) const {
    return precisions.middleCols(i * dU(), dU());
  }

  Eigen::MatrixXd states;        ///< dX × R, raw states x_i (one per column)
  Eigen::MatrixXd target_means;  ///< dU × R, μ*_i = K_t x_i + k_t
  Eigen::MatrixXd precisions;    ///< dU × (dU·R), column block i is P_i = C_t⁻¹
};

/// What one Fit() did. Losses are over the whole training set:
/// data term (1/(2R)) Σ_i r_iᵀ P_i r_i, total = data term + weight_decay · ½‖θ‖².
struct SStepSummary {
  int rows = 0;
  int iterations = 0;
  bool normalization_computed = false;  ///< true if this Fit() computed (and froze) it
  double data_loss_before = 0.0;
  double data_loss_after = 0.0;
  double loss_before = 0.0;
  double loss_after = 0.0;
};

/// Scratch memory for evaluating a GlobalPolicy (Means, Act, Loss). Make with MakeWorkspace().
struct PolicyWorkspace {
  MlpWorkspace mlp;
  Eigen::MatrixXd normalized;  ///< dX × max_batch
  Eigen::MatrixXd means;       ///< dU × max_batch (Act, DataLoss)
  Eigen::VectorXd weighted;    ///< dU scratch (DataLoss)
};

/// Scratch for PrecisionWeightedLoss with up to max_batch columns.
struct LossWorkspace {
  MlpWorkspace mlp;
  Eigen::MatrixXd residual;         ///< dU × max_batch: r_j = target_j − μ_θ(input_j)
  Eigen::MatrixXd output_gradient;  ///< dU × max_batch: dL/dμ_θ = −P_j r_j / normalizer
};

/// A LossWorkspace for `mlp` and batches of up to `max_batch` columns.
LossWorkspace MakeLossWorkspace(const Mlp& mlp, int max_batch);

/// Precision-weighted loss of one minibatch and its gradient (the S-step's hot path):
///   L = (1/(2·normalizer)) Σ_j r_jᵀ P_j r_j + weight_decay · ½‖θ‖²,  r_j = target_j −
///   μ_θ(input_j).
/// [in]  inputs      normalised inputs, mlp.input_size() × b (1 ≤ b ≤ ws max batch)
/// [in]  targets     mlp.output_size() × b
/// [in]  precisions  dU × (dU·b), block j = P_j (symmetric)
/// [out] ws          residuals and dL/dμ_θ in the first b columns (for input gradients: pass
///                   ws.output_gradient to Mlp::Backward with an input_gradient argument)
/// [out] gradient    dL/dθ, size mlp.num_parameters()
/// Returns L. No allocation.
double PrecisionWeightedLoss(const Mlp& mlp, const Eigen::Ref<const Eigen::MatrixXd>& inputs,
                             const Eigen::Ref<const Eigen::MatrixXd>& targets,
                             const Eigen::Ref<const Eigen::MatrixXd>& precisions, double normalizer,
                             double weight_decay, LossWorkspace& ws,
                             Eigen::Ref<Eigen::VectorXd> gradient);

/// Closed-form state-independent covariance (thesis eq. 5.25): Σ_π = [(1/R) Σ_i P_i]⁻¹ for
/// kFull, diag(1 / (1/R) Σ_i [P_i]_jj) for every other mode. `precisions` is dU × (dU·R), R ≥ 1, each
/// block symmetric positive definite. The result is symmetric positive definite.
Eigen::MatrixXd ClosedFormCovariance(const Eigen::Ref<const Eigen::MatrixXd>& precisions,
                                     CovarianceMode mode);

/// π_θ(u|x) = N(μ_θ(x), Σ_π) with its S-step. Evaluation is const and uses a caller's workspace;
/// Fit() mutates the policy and uses internal buffers (sized once per training-set size).
class GlobalPolicy {
 public:
  /// A fresh network initialised from `init_stream`, identity normalisation, Σ_π = v₀·I (v₀ =
  /// constant_variance for kConstant, initial_variance otherwise).
  /// @throws std::invalid_argument if `options` is invalid or dX, dU < 1.
  GlobalPolicy(int dX, int dU, const GlobalPolicyOptions& options, RandomStream& init_stream);

  int dX() const { return dX_; }
  int dU() const { return dU_; }
  const GlobalPolicyOptions& options() const { return options_; }

  /// One S-step on `data` (dX, dU must match; rows ≥ 1): on the first call computes and freezes
  /// the normalisation, then `options().iterations` Adam steps on minibatches drawn with
  /// `shuffle_stream`, then, if `refit_covariance` and the mode is not kConstant, sets Σ_π in
  /// closed form (thesis eq. 5.25) from data.precisions; otherwise Σ_π is kept.
  /// Same policy state, data and stream → bit-identical result. After the first call with a
  /// given row count, further calls with the same row count allocate nothing.
  SStepSummary Fit(const PolicyTrainingSet& data, RandomStream& shuffle_stream,
                   bool refit_covariance = true);

  /// Workspace for Means/Act/Loss with up to `max_batch` columns per forward pass.
  PolicyWorkspace MakeWorkspace(int max_batch) const;

  /// μ_θ for each column of `states` (dX × n, any n ≥ 1; evaluated in chunks of
  /// ws.mlp.max_batch() columns) into `means` (dU × n). No allocation.
  void Means(const Eigen::Ref<const Eigen::MatrixXd>& states, Eigen::Ref<Eigen::MatrixXd> means,
             PolicyWorkspace& ws) const;

  /// Samples u = μ_θ(x) + L ξ with L the lower Cholesky factor of Σ_π, given ξ (dU) ~ N(0, I).
  /// Pass ξ = 0 for the noise-free mean. No allocation.
  void Act(const Eigen::Ref<const Eigen::VectorXd>& x,
           const Eigen::Ref<const Eigen::VectorXd>& noise, Eigen::Ref<Eigen::VectorXd> u,
           PolicyWorkspace& ws) const;

  /// The data term (1/(2R)) Σ_i r_iᵀ P_i r_i over a whole training set (no weight decay).
  double DataLoss(const PolicyTrainingSet& data, PolicyWorkspace& ws) const;
  /// weight_decay · ½‖θ‖².
  double WeightDecayLoss() const;

  const Mlp& network() const { return network_; }
  /// For tests and tools; changing the parameters leaves the Adam state as it was.
  Mlp& mutable_network() { return network_; }
  /// Σ_π (dU × dU, SPD) and its lower Cholesky factor.
  const Eigen::MatrixXd& covariance() const { return covariance_; }
  const Eigen::MatrixXd& covariance_cholesky() const { return covariance_cholesky_; }
  /// x̃ = scale ⊙ x + bias. Identity until the first Fit().
  const Eigen::VectorXd& normalization_scale() const { return scale_; }
  const Eigen::VectorXd& normalization_bias() const { return bias_; }
  bool normalization_frozen() const { return normalization_frozen_; }
  /// Adam steps taken over the policy's lifetime.
  std::int64_t adam_steps() const { return adam_steps_; }

  /// Text checkpoint of everything Fit() changes: parameters, normalisation, Σ_π and the Adam
  /// state. Doubles are written as hexadecimal floats, so Restore() is bit exact.
  std::string Serialize() const;
  /// Restores a Serialize() text into this policy. Returns false (policy unchanged) and a reason in
  /// `why` (if non-null) if the text is malformed or its layer sizes differ from this network's.
  bool Restore(std::string_view text, std::string* why);

 private:
  void ComputeNormalization(const Eigen::MatrixXd& states);
  void SetCovariance(const Eigen::MatrixXd& covariance);
  void AdamStep();
  void Shuffle(RandomStream& shuffle_stream);
  void GatherMinibatch(const PolicyTrainingSet& data, RandomStream& shuffle_stream);

  int dX_;
  int dU_;
  GlobalPolicyOptions options_;
  Mlp network_;
  Eigen::VectorXd scale_;
  Eigen::VectorXd bias_;
  bool normalization_frozen_ = false;
  Eigen::MatrixXd covariance_;
  Eigen::MatrixXd covariance_cholesky_;
  Eigen::LLT<Eigen::MatrixXd> covariance_llt_;

  // Adam state (persists across Fit calls).
  Eigen::VectorXd adam_m_;
  Eigen::VectorXd adam_v_;
  std::int64_t adam_steps_ = 0;

  // Training buffers, sized at construction (per minibatch) or per row count (per data set).
  LossWorkspace train_ws_;
  PolicyWorkspace eval_ws_;
  Eigen::VectorXd gradient_;
  Eigen::MatrixXd batch_inputs_;       // dX × B
  Eigen::MatrixXd batch_targets_;      // dU × B
  Eigen::MatrixXd batch_precisions_;   // dU × (dU·B)
  Eigen::MatrixXd normalized_states_;  // dX × R
  Eigen::MatrixXd mean_precision_;     // dU × dU
  Eigen::MatrixXd new_covariance_;     // dU × dU
  std::vector<int> order_;             // permutation of the R rows
  int cursor_ = 0;
  int usable_rows_ = 0;
};

}  // namespace gps::policy
