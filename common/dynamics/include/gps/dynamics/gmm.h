#pragma once

// Gaussian mixture model fitted by expectation-maximisation, the global prior behind the dynamics
// and policy-linearisation fits (thesis sec. 5.3 step 2, fig. 5.2; reference `utility/gmm.py`).
//
// Objective. EM maximises the penalised log-likelihood
//   J(θ) = Σ_n log Σ_k π_k N(y_n | μ_k, Σ_k) + Σ_k log p₀(μ_k, Σ_k),
//   log p₀(μ, Σ) = −(a/2) log|Σ| − ½ tr(Ψ Σ⁻¹) − (a/2) (μ − m₀)ᵀ Σ⁻¹ (μ − m₀)   (+ const),
// a weak normal-inverse-Wishart-type prior of a pseudo-points at the data's own mean m₀ and
// covariance C (Ψ = a·C + ε·N̄·I, N̄ = N/K the average cluster size, ε = em_jitter).
// Its exact M-step is
//   μ_k = (Σ_n r_nk y_n + a m₀) / (N_k + a),
//   Σ_k = (Σ_n r_nk (y_n − μ_k)(y_n − μ_k)ᵀ + a (μ_k − m₀)(μ_k − m₀)ᵀ + Ψ) / (N_k + a),
// so every EM iteration provably does not decrease J. Why this rather than the reference:
//  * The reference adds 1e-6·I to Σ_k after an ML M-step ("quick and dirty"), which is not the
//    maximiser of any fixed objective, so its log-likelihood can go down. Here the jitter is the
//    ε·N̄·I part of Ψ: ≈ ε for a cluster of average size, more for smaller clusters.
//  * The reference "reboots" clusters with π_k < 1e-4/K by refitting them to all data with uniform
//    weights, a move outside EM that can lower the likelihood. Here a cluster whose
//    responsibilities vanish (N_k → 0) converges to (m₀, C + ε/f·I) by the M-step above — the
//    reference's reboot target — so small clusters reboot smoothly and EM stays monotone
//    (a = em_reboot_mass·N̄, the reference's threshold mass). Empty clusters give no NaN.
// For a cluster of typical size (N_k ≈ N̄ ≫ a) the means differ from the reference's ML ones by
// a relative O(em_reboot_mass) = 1e-4, but the covariances by a·(C + (μ_k − m₀)(μ_k − m₀)ᵀ)/N_k,
// i.e. relative O(em_reboot_mass · ‖C‖/‖Σ_k‖): clusters much tighter than the whole data set
// are widened noticeably (measured 4–11 % for blobs ~200× tighter than the data,
// tests/reference/dynamics_test.cc).
//
// Cost. Responsibilities below ρ = 10⁻³·eps·a/(4N²) are set to exactly 0: provably (gmm.cc) this
// moves Σ_k, μ_k and N_k by a thousandth of one rounding. The M-step then only touches the
// points a cluster owns, and the E-step skips the full Mahalanobis solve of every pair whose
// responsibility a bound from the leading third of the coordinates already proves below ρ
// (D ≥ 12). In MD-GPS refits at thesis sizes 3–6 % of the pairs are evaluated once the clusters
// have settled, ~98 % right after a random initialisation. After the first Update with given
// (D, N, K) the EM loop allocates nothing.

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "gps/base/compute_level.h"
#include "gps/base/random.h"

namespace gps::dynamics {

/// Settings of the EM fit (dynamics.prior.em_* and policy_linearization.prior.em_* of
/// proto/experiment.proto under the schema's names; the reference's `utility/gmm.py`,
/// `GMM.update`). No defaults here: the schema holds them (mdgps::DefaultOptions()); a
/// default-constructed struct is all zeros and fails IsValid.
struct GmmOptions {
  /// Maximum number of EM iterations (M-steps) per Update().
  int em_max_iterations{};
  /// Converged when J_i − J_{i−1} ≤ em_tolerance·N: the mean gain per point, in nats, is below
  /// `em_tolerance`. The reference compares with 1e-5·LL_prev, sign included, so it can only fire
  /// for a positive log-likelihood; and any test relative to |J| depends on the data's units (a
  /// change of units shifts J by a constant), while the gain per point does not. An absolute gain
  /// also does not stop on the slow plateau that follows a random hard assignment, where all
  /// clusters start as near-copies of the data's Gaussian (observed: ~70 iterations of relative
  /// gains ≈ 1e-5 before two well-separated blobs split).
  /// Measured in a 5-iteration MD-GPS run (thesis gains, 40 refits): warm refits mostly end at an
  /// exact fixed point, so 1e-5 and 1e-6 stopped every refit at the same iteration (identical
  /// fits); 1e-4 saved ~20 % of the dynamics EM iterations but changed the fitted F_t by 1 % on
  /// average and up to 66 % at single steps. The configuration's 1e-5 is the default.
  double em_tolerance{};
  /// ε: variance added to every cluster of average size (reference M-step jitter 1e-6).
  double em_jitter{};
  /// f: prior mass in units of the average cluster size, a = f·N/K (reference reboot 1e-4/K).
  double em_reboot_mass{};
  /// Start EM from the previous parameters when K and the dimension are unchanged.
  bool warm_start{};
  /// Instruction-set level of the dense kernels (triangular solves, rank updates;
  /// gps/base/compute_level.h). The baseline is bit-identical to the code before levels; every
  /// level gives the same bits on every CPU that runs it. FromConfig fills it from compute.level.
  ComputeLevel compute_level{};

  /// True if every field is in range; otherwise false and the reason in *why (if non-null).
  bool IsValid(std::string* why) const;
};

/// What one Update() did.
struct EmSummary {
  bool reinitialised = false;  ///< random hard assignment (true) or warm start (false)
  int iterations = 0;          ///< M-steps performed
  bool converged = false;      ///< em_tolerance test fired before em_max_iterations
  /// J(θ_i) for i = 0 (start) .. iterations; non-decreasing up to round-off.
  std::vector<double> objective;
  /// Σ_n log p(y_n) at the final parameters (the penalty excluded).
  double log_likelihood = 0.0;
  /// Covariances that needed extra diagonal jitter to factorise (expected 0; see gmm.cc).
  int cholesky_repairs = 0;
  /// Share of (point, cluster) pairs whose full Mahalanobis term the last E-step computed; the
  /// others were pruned by a bound that proves their responsibility negligible (see gmm.cc).
  double evaluated_fraction = 1.0;
};

/// Normal-inverse-Wishart hyper-parameters of a D-dimensional Gaussian (reference
/// `DynamicsPriorGMM.eval`): prior mean mu0, scatter Phi (D×D, SPD), mean strength m and
/// degrees-of-freedom offset n0.
struct NiwPrior {
  Eigen::VectorXd mu0;
  Eigen::MatrixXd Phi;
  double m = 0.0;
  double n0 = 0.0;
};

/// Scratch space for Gmm::Inference() and Gmm::LogDensity(); resized only when the point count,
/// K or D changes, so repeated calls with the same sizes do not allocate.
struct GmmInferenceWorkspace {
  Eigen::MatrixXd centered;  // D × M
  Eigen::MatrixXd log_resp;  // M × K
  Eigen::MatrixXd shifted;   // M × K, exp(log_resp − row max)
  Eigen::VectorXd row_max;   // M
  Eigen::VectorXd row_sum;   // M
  Eigen::VectorXd weights;   // K
  Eigen::VectorXd diff;      // D
};

/// log Σ_i exp(v_i), stable; −∞ for an empty or all −∞ vector (reference `logsum`).
double LogSumExp(const Eigen::Ref<const Eigen::VectorXd>& v);

/// A K-component Gaussian mixture in R^D fitted by EM. Points are passed as D × N matrices, one
/// point per column. Randomness (the initial assignment) comes only from the stream given at
/// construction, so equal seeds and data give bit-identical fits.
class Gmm {
 public:
  /// @throws std::invalid_argument if !options.IsValid().
  Gmm(const GmmOptions& options, RandomStream rng);

  /// Fits K clusters to `points` (D × N, N ≥ 1, finite). Re-initialises by random hard assignment
  /// unless warm_start is on and the model already has K clusters of dimension D.
  /// REQUIRES: K ≥ 1.
  EmSummary Update(const Eigen::Ref<const Eigen::MatrixXd>& points, int K);

  /// Prior for a set of M query points (D × M, M ≥ 1): per-point responsibilities (with log π)
  /// averaged over the points, w_k; μ0 = Σ w_k μ_k; Φ = Σ w_k (Σ_k + (μ_k − μ0)(μ_k − μ0)ᵀ);
  /// m = 1; n0 = max(0, (N_g − 2 − D)/N_g), N_g = the point count of the last Update (reference
  /// `GMM.inference`, which keeps N_g from the last re-initialisation, stale under warm start).
  /// Strength scaling is the caller's. REQUIRES: fitted().
  void Inference(const Eigen::Ref<const Eigen::MatrixXd>& points, GmmInferenceWorkspace* ws,
                 NiwPrior* prior) const;

  /// Replaces the model by the given parameters, as if an Update() on `num_points` points had
  /// ended there: K log-weights, D × K means, K covariances (D × D, symmetric positive definite).
  /// For tests that hold Inference() to another implementation on identical parameters, and for
  /// tools that load a saved model. A later Update() with the same K and D warm-starts from them.
  /// REQUIRES: K ≥ 1, D ≥ 1, num_points ≥ 1, matching sizes, finite values.
  /// @throws std::invalid_argument if a covariance is not positive definite.
  void SetParameters(const Eigen::Ref<const Eigen::VectorXd>& log_weights,
                     const Eigen::Ref<const Eigen::MatrixXd>& means,
                     const std::vector<Eigen::MatrixXd>& covariances, int num_points);

  /// log p(y) of each column of `points` under the mixture (D × M in, M out).
  void LogDensity(const Eigen::Ref<const Eigen::MatrixXd>& points, GmmInferenceWorkspace* ws,
                  Eigen::Ref<Eigen::VectorXd> log_density) const;

  bool fitted() const { return K_ > 0; }
  int num_clusters() const { return K_; }
  int dim() const { return D_; }
  int num_points() const { return N_; }
  const Eigen::VectorXd& log_weights() const { return log_pi_; }              ///< K, log π_k
  const Eigen::MatrixXd& means() const { return mu_; }                        ///< D × K
  const std::vector<Eigen::MatrixXd>& covariances() const { return sigma_; }  ///< K × (D × D)
  const GmmOptions& options() const { return options_; }

 private:
  void Resize(int D, int N, int K);
  void ComputeDataMoments(const Eigen::Ref<const Eigen::MatrixXd>& points);
  void InitialiseByRandomAssignment(const Eigen::Ref<const Eigen::MatrixXd>& points);
  // L_k⁻¹ into chol_inverse_[k] at the levels above the baseline (gmm.cc SolveLowerInPlace).
  void InvertFactor(int k);
  // Factorises every Σ_k into chol_[k] (repairing with jitter if needed), returns repairs.
  int FactoriseCovariances();
  // E-step at the current parameters: fills resp_ with the responsibilities (negligible ones
  // exactly 0, see gmm.cc) and returns J.
  double EStep(const Eigen::Ref<const Eigen::MatrixXd>& points, double* log_likelihood);
  // M-step of the penalised objective from the responsibilities in resp_.
  void MStep(const Eigen::Ref<const Eigen::MatrixXd>& points);
  // Cluster k's M-step from the responsibilities resp_.col(k); returns N_k.
  double FitCluster(const Eigen::Ref<const Eigen::MatrixXd>& points, int k);
  // Log component densities (without log π) of `points` into `out` (M × K); `centered` is D × ≥M
  // scratch.
  void ComponentLogDensities(const Eigen::Ref<const Eigen::MatrixXd>& points,
                             Eigen::MatrixXd* centered, Eigen::MatrixXd* out) const;

  GmmOptions options_;
  RandomStream rng_;
  int D_ = 0, N_ = 0, K_ = 0;

  // Parameters.
  Eigen::VectorXd log_pi_;                         // K
  Eigen::MatrixXd mu_;                             // D × K
  std::vector<Eigen::MatrixXd> sigma_;             // K × (D × D)
  std::vector<Eigen::LLT<Eigen::MatrixXd>> chol_;  // factors of sigma_ (kept for Inference)
  std::vector<Eigen::MatrixXd> chol_inverse_;      // L_k⁻¹, above the baseline level only
  Eigen::VectorXd half_log_det_;                   // K, Σ_i log L_ii

  // Penalty of the current Update: pseudo-points a, centre m₀, Ψ and its Cholesky factor.
  double prior_mass_ = 0.0;
  Eigen::VectorXd prior_mean_;                     // D
  Eigen::MatrixXd prior_scatter_;                  // D × D, Ψ
  Eigen::LLT<Eigen::MatrixXd> prior_scatter_llt_;  // D, factorises Ψ
  Eigen::MatrixXd prior_scatter_chol_;             // D × D, lower L_Ψ (upper part zero)
  // Responsibilities / inference weights below these are exactly 0 (see gmm.cc); set per Update.
  double negligible_responsibility_ = 0.0;
  double negligible_weight_ = 0.0;

  // EM workspace, sized by Resize(): nothing in the EM loop allocates once these are sized.
  Eigen::MatrixXd centered_;  // D × (N + D + 1): points − μ_k, then L_Ψ, then μ_k − m₀
  Eigen::MatrixXd resp_;      // N × K: log densities, then responsibilities
  Eigen::MatrixXd bound_;     // N × K: upper bounds on ℓ_nk + log π_k (pruning)
  Eigen::VectorXd offset_;    // K: log π_k − (D/2) log 2π − Σ_i log L_ii
  std::vector<Eigen::Index> best_;  // N: cluster of the largest bound
  int prefix_dim_ = 0;              // leading coordinates used by the bound
  double evaluated_fraction_ = 1.0;
  Eigen::VectorXd row_max_;      // N
  Eigen::VectorXd row_sum_;      // N
  Eigen::VectorXd diff_;         // D
  std::vector<int> owned_;       // N: indices of the points with r_nk > 0
  std::vector<int> assignment_;  // N
};

}  // namespace gps::dynamics
