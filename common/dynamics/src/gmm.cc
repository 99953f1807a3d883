#include "gps/dynamics/gmm.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>

#include "gmm_kernels.h"
#include "gps/base/check.h"

namespace gps::dynamics {
namespace {

constexpr double kNegInf = -std::numeric_limits<double>::infinity();
constexpr double kEpsilon = std::numeric_limits<double>::epsilon();

// Columns per triangular solve / rank update. Eigen packs its operands into buffers that live on
// the stack below EIGEN_STACK_ALLOCATION_LIMIT (128 KiB) and on the heap above it; blocks of 256
// columns keep D ≤ 60 on the stack, so the EM loop never allocates. Costs nothing measurable
// (the kernels block internally anyway).
constexpr Eigen::Index kColumnBlock = 256;

// B ← L⁻¹ B for the lower triangle of `lower` (e.g. LLT::matrixLLT()), in column blocks, by the
// kernels of `level` (gmm_kernels.h; the baseline is this code).
// Above the baseline, with `inverse` = the factor's L⁻¹ (whose leading block inverts the leading
// block of `lower`), as the product B ← L⁻¹ B.
void SolveLowerInPlace(ComputeLevel level, const Eigen::Ref<const Eigen::MatrixXd>& lower,
                       const Eigen::MatrixXd& inverse, Eigen::Ref<Eigen::MatrixXd> B) {
#if defined(GPS_DYNAMICS_X86_LEVELS)
  if (level == ComputeLevel::kX86_64_v3 || level == ComputeLevel::kX86_64_v4) {
    const bool v3 = level == ComputeLevel::kX86_64_v3;
    if (lower.rows() <= kernels::kMaxProductDim && inverse.rows() >= lower.rows()) {
      (v3 ? kernels::x86_64_v3::MultiplyLowerInPlace : kernels::x86_64_v4::MultiplyLowerInPlace)(
          inverse.data(), inverse.outerStride(), lower.rows(), B.data(), B.outerStride(), B.cols());
    } else {
      (v3 ? kernels::x86_64_v3::SolveLowerInPlace : kernels::x86_64_v4::SolveLowerInPlace)(
          lower.data(), lower.outerStride(), lower.rows(), B.data(), B.outerStride(), B.cols());
    }
    return;
  }
#endif
  (void)level;
  (void)inverse;
  for (Eigen::Index c = 0; c < B.cols(); c += kColumnBlock) {
    auto block = B.middleCols(c, std::min(kColumnBlock, B.cols() - c));
    lower.triangularView<Eigen::Lower>().solveInPlace(block);
  }
}

// Lower triangle of S += alpha·X Xᵀ, in column blocks of X (a reassociation of the sum), by the
// kernels of `level`.
void RankUpdateLower(ComputeLevel level, const Eigen::Ref<const Eigen::MatrixXd>& X, double alpha,
                     Eigen::MatrixXd* S) {
#if defined(GPS_DYNAMICS_X86_LEVELS)
  if (level == ComputeLevel::kX86_64_v3 || level == ComputeLevel::kX86_64_v4) {
    (level == ComputeLevel::kX86_64_v3 ? kernels::x86_64_v3::RankUpdateLower
                                       : kernels::x86_64_v4::RankUpdateLower)(
        X.data(), X.outerStride(), X.rows(), X.cols(), alpha, S->data(), S->outerStride());
    return;
  }
#endif
  (void)level;
  for (Eigen::Index c = 0; c < X.cols(); c += kColumnBlock) {
    S->selfadjointView<Eigen::Lower>().rankUpdate(
        X.middleCols(c, std::min(kColumnBlock, X.cols() - c)), alpha);
  }
}

// Mirrors the lower triangle of a square matrix into its upper triangle.
void CopyLowerToUpper(Eigen::Ref<Eigen::MatrixXd> A) {
  for (Eigen::Index j = 0; j < A.cols(); ++j) {
    for (Eigen::Index i = 0; i < j; ++i) A(i, j) = A(j, i);
  }
}

// Row-wise log-sum-exp of A (M × K), vectorised down each column: row_max, shifted =
// exp(A − row max) and row_sum = Σ_k shifted, so that log Σ_k exp(A(m, k)) = row_max + log row_sum
// (see RowLse). An all −∞ row is shifted by 0 instead of −∞ (no NaN).
void RowSumExp(const Eigen::MatrixXd& A, Eigen::VectorXd* row_max, Eigen::MatrixXd* shifted,
               Eigen::VectorXd* row_sum) {
  *row_max = A.rowwise().maxCoeff();
  for (Eigen::Index m = 0; m < A.rows(); ++m) {
    if ((*row_max)(m) == kNegInf) (*row_max)(m) = 0.0;
  }
  for (Eigen::Index k = 0; k < A.cols(); ++k) {
    shifted->col(k).array() = (A.col(k) - *row_max).array().exp();
  }
  *row_sum = shifted->rowwise().sum();
}

// lse(m) = log Σ_k exp(A(m, k)) from RowSumExp's output; −∞ for an all −∞ row (reference `logsum`).
void RowLse(const Eigen::MatrixXd& A, const Eigen::VectorXd& row_max,
            const Eigen::VectorXd& row_sum, Eigen::Ref<Eigen::VectorXd> lse) {
  for (Eigen::Index m = 0; m < A.rows(); ++m) {
    lse(m) = A.row(m).maxCoeff() == kNegInf ? kNegInf : row_max(m) + std::log(row_sum(m));
  }
}

}  // namespace

bool GmmOptions::IsValid(std::string* why) const {
  auto fail = [why](const char* reason) {
    if (why != nullptr) *why = reason;
    return false;
  };
  if (em_max_iterations < 1) return fail("em_max_iterations must be >= 1");
  if (!(em_tolerance >= 0.0)) return fail("em_tolerance must be >= 0");
  if (!(em_jitter > 0.0)) return fail("em_jitter must be > 0 (keeps Σ_k SPD)");
  // f > 0 keeps the M-step defined for a cluster with no responsibility (N_k = 0).
  if (!(em_reboot_mass > 0.0)) return fail("em_reboot_mass must be > 0");
  if (const Status level = CheckComputeLevel(compute_level); !level.ok()) {
    if (why != nullptr) *why = level.message();
    return false;
  }
  return true;
}

double LogSumExp(const Eigen::Ref<const Eigen::VectorXd>& v) {
  if (v.size() == 0) return kNegInf;
  const double m = v.maxCoeff();
  if (m == kNegInf) return kNegInf;
  return m + std::log((v.array() - m).exp().sum());
}

Gmm::Gmm(const GmmOptions& options, RandomStream rng) : options_(options), rng_(rng) {
  std::string why;
  if (!options_.IsValid(&why)) throw std::invalid_argument("GmmOptions: " + why);
}

void Gmm::Resize(int D, int N, int K) {
  if (D != D_ || K != K_) {
    log_pi_.resize(K);
    mu_.resize(D, K);
    sigma_.assign(K, Eigen::MatrixXd::Zero(D, D));
    chol_.assign(K, Eigen::LLT<Eigen::MatrixXd>(D));
    // Only the levels above the baseline use L_k⁻¹ (SolveLowerInPlace).
    chol_inverse_.assign(K, options_.compute_level == ComputeLevel::kBaseline
                                ? Eigen::MatrixXd()
                                : Eigen::MatrixXd::Zero(D, D));
    half_log_det_.resize(K);
    prior_mean_.resize(D);
    prior_scatter_.resize(D, D);
    prior_scatter_llt_ = Eigen::LLT<Eigen::MatrixXd>(D);
    prior_scatter_chol_.resize(D, D);
    diff_.resize(D);
  }
  // Eigen's resize() keeps the buffer when the size is unchanged: a full prior buffer (constant
  // N) reuses the same workspace every refit.
  centered_.resize(D, N + D + 1);
  resp_.resize(N, K);
  bound_.resize(N, K);
  offset_.resize(K);
  best_.resize(N);
  row_max_.resize(N);
  row_sum_.resize(N);
  owned_.resize(N);
  assignment_.resize(N);
  D_ = D;
  K_ = K;
  N_ = N;
  // Prefix length of the pruning bound (see EStep): a third of the coordinates costs a ninth of
  // a full solve; below 12 dimensions every pair is evaluated in full.
  prefix_dim_ = D >= 12 ? D / 3 : D;
}

void Gmm::ComputeDataMoments(const Eigen::Ref<const Eigen::MatrixXd>& points) {
  const double N = static_cast<double>(N_);
  const double mean_cluster_size = N / K_;
  prior_mass_ = options_.em_reboot_mass * mean_cluster_size;
  prior_mean_.noalias() = points.rowwise().sum() / N;
  centered_.leftCols(N_).noalias() = points.colwise() - prior_mean_;
  // Ψ = a·C + ε·N̄·I with C the (biased) data covariance.
  prior_scatter_.setZero();
  RankUpdateLower(options_.compute_level, centered_.leftCols(N_), prior_mass_ / N, &prior_scatter_);
  prior_scatter_.diagonal().array() += options_.em_jitter * mean_cluster_size;
  CopyLowerToUpper(prior_scatter_);
  prior_scatter_llt_.compute(prior_scatter_);
  GPS_DEMAND(prior_scatter_llt_.info() == Eigen::Success);  // Ψ ⪰ ε·N̄·I by construction
  prior_scatter_chol_ = prior_scatter_llt_.matrixL();

  // Negligible responsibilities. Any y_n − μ_k (μ_k a convex combination of points and m₀) has
  // C-Mahalanobis length² ≤ 4N (each point's is ≤ N for the biased C), so its outer product is
  // ⪯ 4N·C ⪯ (4N/a)·Ψ. The responsibilities below ρ = 10⁻³·eps·a/(4N²) of up to N points thus add
  // ⪯ 10⁻³·eps·Ψ to a scatter that contains Ψ, and less than 10⁻³·eps·a to N_k + a ≥ a: zeroing
  // them changes Σ_k, μ_k and N_k + a by a thousandth of one rounding, while their points drop
  // out of the M-step's rank update (in D = 30 with ~20 points per cluster nearly all of them).
  negligible_responsibility_ = 1e-3 * kEpsilon * prior_mass_ / (4.0 * N * N);
  // Inference weights: every Σ_j ⪰ Ψ/(N_j + a) ⪰ a·C/(N + a), so Φ ⪰ a·C/(N + a), while a term
  // w_k (Σ_k + (μ_k − μ0)(μ_k − μ0)ᵀ) is ⪯ w_k·9N·C (Σ_k ⪯ (4N + 1)·C up to the jitter). K terms
  // below this weight add ⪯ 10⁻³·eps·Φ.
  negligible_weight_ = 1e-3 * kEpsilon * prior_mass_ / (9.0 * K_ * N * (N + prior_mass_));
}

double Gmm::FitCluster(const Eigen::Ref<const Eigen::MatrixXd>& points, int k) {
  const double a = prior_mass_;
  // Only the points with r_nk > 0 (after zeroing negligible ones in the E-step) contribute.
  int owned = 0;
  double Nk = 0.0;
  auto mean = mu_.col(k);
  mean.setZero();
  for (int n = 0; n < N_; ++n) {
    const double r = resp_(n, k);
    if (r == 0.0) continue;
    owned_[owned++] = n;
    Nk += r;
    mean.noalias() += r * points.col(n);
  }
  // μ_k = (Σ_n r_nk y_n + a m₀) / (N_k + a): defined (= m₀) even for an empty cluster.
  mean += a * prior_mean_;
  mean /= (Nk + a);
  // Σ_k = (Σ_n r_nk (y_n − μ_k)(y_n − μ_k)ᵀ + a (μ_k − m₀)(μ_k − m₀)ᵀ + Ψ) / (N_k + a).
  // Centred owned points scaled by √r_nk, then one symmetric rank-`owned` update (1/|cluster|
  // scaling; the reference's initial covariance uses 1/K instead).
  for (int j = 0; j < owned; ++j) {
    const int n = owned_[j];
    centered_.col(j).noalias() = std::sqrt(resp_(n, k)) * (points.col(n) - mean);
  }
  Eigen::MatrixXd& sigma = sigma_[k];
  sigma = prior_scatter_;
  RankUpdateLower(options_.compute_level, centered_.leftCols(owned), 1.0, &sigma);
  diff_ = mean - prior_mean_;
  sigma.selfadjointView<Eigen::Lower>().rankUpdate(diff_, a);
  sigma /= (Nk + a);
  CopyLowerToUpper(sigma);
  return Nk;
}

void Gmm::InitialiseByRandomAssignment(const Eigen::Ref<const Eigen::MatrixXd>& points) {
  // Reference `GMM.update` initialisation: each point to a uniformly drawn cluster (no k-means). An
  // empty cluster gets (m₀, Ψ/a) from the prior instead of the reference's NaN mean.
  resp_.setZero();
  for (int n = 0; n < N_; ++n) {
    assignment_[n] = static_cast<int>(rng_.UniformInt(static_cast<std::uint64_t>(K_)));
    resp_(n, assignment_[n]) = 1.0;
  }
  for (int k = 0; k < K_; ++k) FitCluster(points, k);
  log_pi_.setConstant(-std::log(static_cast<double>(K_)));
}

void Gmm::InvertFactor(int k) {
#if defined(GPS_DYNAMICS_X86_LEVELS)
  const ComputeLevel level = options_.compute_level;
  if ((level == ComputeLevel::kX86_64_v3 || level == ComputeLevel::kX86_64_v4) &&
      D_ <= kernels::kMaxProductDim) {
    Eigen::MatrixXd& inverse = chol_inverse_[k];
    (level == ComputeLevel::kX86_64_v3 ? kernels::x86_64_v3::InvertLower
                                       : kernels::x86_64_v4::InvertLower)(
        chol_[k].matrixLLT().data(), chol_[k].matrixLLT().outerStride(), D_, inverse.data(),
        inverse.outerStride());
  }
#endif
  (void)k;
}

int Gmm::FactoriseCovariances() {
  int repairs = 0;
  for (int k = 0; k < K_; ++k) {
    chol_[k].compute(sigma_[k]);
    // Σ_k ⪰ ε·N̄/(N_k + a)·I by construction, so this only fires if round-off in extreme data
    // (huge offsets against ε) destroys definiteness; the repaired Σ_k becomes the parameter.
    double jitter = options_.em_jitter * std::max(1.0, sigma_[k].diagonal().mean());
    while (chol_[k].info() != Eigen::Success) {
      GPS_DEMAND(std::isfinite(jitter));
      sigma_[k].diagonal().array() += jitter;
      jitter *= 10.0;
      chol_[k].compute(sigma_[k]);
      ++repairs;
    }
    half_log_det_(k) = chol_[k].matrixLLT().diagonal().array().log().sum();
    InvertFactor(k);
  }
  return repairs;
}

void Gmm::ComponentLogDensities(const Eigen::Ref<const Eigen::MatrixXd>& points,
                                Eigen::MatrixXd* centered, Eigen::MatrixXd* out) const {
  const double log_norm = 0.5 * D_ * std::log(2.0 * std::numbers::pi);
  const Eigen::Index M = points.cols();
  for (int k = 0; k < K_; ++k) {
    // ℓ_nk = −(D/2) log 2π − Σ_i log L_ii − ½ ‖L⁻¹ (y_n − μ_k)‖²   (reference `GMM.estep`)
    centered->leftCols(M).noalias() = points.colwise() - mu_.col(k);
    SolveLowerInPlace(options_.compute_level, chol_[k].matrixLLT(), chol_inverse_[k],
                      centered->leftCols(M));
    out->col(k).noalias() = -0.5 * centered->leftCols(M).colwise().squaredNorm().transpose();
    out->col(k).array() -= half_log_det_(k) + log_norm;
  }
}

double Gmm::EStep(const Eigen::Ref<const Eigen::MatrixXd>& points, double* log_likelihood) {
  const int N = N_, D = D_, j = prefix_dim_;
  const double a = prior_mass_;
  const double log_norm = 0.5 * D * std::log(2.0 * std::numbers::pi);
  const double log_negligible = std::log(negligible_responsibility_);
  // Penalty Σ_k log p₀(μ_k, Σ_k): −a Σ log L_ii − ½ ‖L⁻¹ L_Ψ‖²_F − (a/2) ‖L⁻¹ (μ_k − m₀)‖², one
  // solve of [L_Ψ, μ_k − m₀] per cluster.
  double penalty = 0.0;
  for (int k = 0; k < K_; ++k) {
    auto block = centered_.leftCols(D + 1);
    block.leftCols(D) = prior_scatter_chol_;
    block.col(D) = mu_.col(k) - prior_mean_;
    SolveLowerInPlace(options_.compute_level, chol_[k].matrixLLT(), chol_inverse_[k], block);
    penalty -= a * half_log_det_(k) + 0.5 * block.leftCols(D).squaredNorm() +
               0.5 * a * block.col(D).squaredNorm();
  }
  // log π_k − (D/2) log 2π − Σ_i log L_ii, so that ℓ_nk + log π_k = offset_k − ½ ‖L⁻¹ (y_n − μ_k)‖².
  for (int k = 0; k < K_; ++k) offset_(k) = log_pi_(k) - (half_log_det_(k) + log_norm);
  // ℓ_nk + log π_k of the points `owned_[0..count)` under cluster k into resp_, by one blocked
  // triangular solve of their centred columns.
  auto evaluate = [&](int k, int count) {
    for (int i = 0; i < count; ++i) centered_.col(i) = points.col(owned_[i]) - mu_.col(k);
    SolveLowerInPlace(options_.compute_level, chol_[k].matrixLLT(), chol_inverse_[k],
                      centered_.leftCols(count));
    for (int i = 0; i < count; ++i) {
      resp_(owned_[i], k) = offset_(k) - 0.5 * centered_.col(i).squaredNorm();
    }
  };
  long evaluated = 0;
  if (j >= D) {
    for (int k = 0; k < K_; ++k) {
      centered_.leftCols(N).noalias() = points.colwise() - mu_.col(k);
      SolveLowerInPlace(options_.compute_level, chol_[k].matrixLLT(), chol_inverse_[k],
                        centered_.leftCols(N));
      resp_.col(k).noalias() = -0.5 * centered_.leftCols(N).colwise().squaredNorm().transpose();
      resp_.col(k).array() += offset_(k);
    }
    evaluated = static_cast<long>(N) * K_;
  } else {
    // Pruning that changes nothing. The first j entries of L⁻¹ d depend only on the first j
    // entries of d (forward substitution), so the leading j × j factor gives the upper bound
    // b_nk = offset_k − ½ ‖L₁₁⁻¹ (y_n − μ_k)₁‖² ≥ ℓ_nk + log π_k at (j/D)² of the cost. Any exact
    // value ℓ_nc + log π_c is a lower bound on the row maximum, and r_nk ≤ exp(ℓ_nk + log π_k −
    // max), so a pair with b_nk < ℓ_nc + log π_c + log ρ has r_nk < ρ and would be zeroed below
    // anyway: only the other pairs get the full solve (1 nat of margin covers round-off in b).
    for (int k = 0; k < K_; ++k) {
      auto head = centered_.topLeftCorner(j, N);
      head.noalias() = points.topRows(j).colwise() - mu_.col(k).head(j);
      SolveLowerInPlace(options_.compute_level, chol_[k].matrixLLT().topLeftCorner(j, j),
                        chol_inverse_[k], head);
      bound_.col(k).noalias() = -0.5 * head.colwise().squaredNorm().transpose();
      bound_.col(k).array() += offset_(k);
    }
    resp_.setConstant(kNegInf);
    // c = the cluster of the largest bound, evaluated exactly first.
    for (int n = 0; n < N; ++n) bound_.row(n).maxCoeff(&best_[n]);
    for (int k = 0; k < K_; ++k) {
      int count = 0;
      for (int n = 0; n < N; ++n) {
        if (best_[n] == k) owned_[count++] = n;
      }
      evaluate(k, count);
      evaluated += count;
    }
    for (int n = 0; n < N; ++n) row_max_(n) = resp_(n, best_[n]) + log_negligible - 1.0;
    for (int k = 0; k < K_; ++k) {
      int count = 0;
      for (int n = 0; n < N; ++n) {
        if (best_[n] != k && bound_(n, k) >= row_max_(n)) owned_[count++] = n;
      }
      evaluate(k, count);
      evaluated += count;
    }
  }
  evaluated_fraction_ = static_cast<double>(evaluated) / (static_cast<double>(N) * K_);

  // Log-sum-exp over clusters, vectorised down each column of the N × K matrix. Entries whose
  // responsibility is below ρ cannot reach it after normalisation (the row sum is ≥ 1), so they
  // are zeroed before the sum: no subnormal arithmetic, and the M-step skips them. Pruned pairs
  // hold −∞ and become 0 the same way.
  row_max_ = resp_.rowwise().maxCoeff();  // finite: each row has an evaluated π_k > 0 entry
  for (int k = 0; k < K_; ++k) {
    auto shifted = resp_.col(k).array();
    shifted -= row_max_.array();
    shifted = (shifted >= log_negligible).select(shifted.exp(), 0.0);
  }
  row_sum_ = resp_.rowwise().sum();
  *log_likelihood = row_max_.sum() + row_sum_.array().log().sum();
  // r_nk = exp(ℓ_nk + log π_k − log-sum-exp_n); those below ρ are exactly zero (see
  // ComputeDataMoments for why that is below round-off).
  const double rho = negligible_responsibility_;
  for (int k = 0; k < K_; ++k) {
    auto r = resp_.col(k).array();
    r = (r >= rho * row_sum_.array()).select(r / row_sum_.array(), 0.0);
  }
  return *log_likelihood + penalty;
}

void Gmm::MStep(const Eigen::Ref<const Eigen::MatrixXd>& points) {
  const double log_N = std::log(static_cast<double>(N_));
  for (int k = 0; k < K_; ++k) {
    const double Nk = FitCluster(points, k);
    log_pi_(k) = std::log(Nk) - log_N;  // π_k = N_k / N (−∞ for a dead cluster: no NaN)
  }
}

EmSummary Gmm::Update(const Eigen::Ref<const Eigen::MatrixXd>& points, int K) {
  GPS_DEMAND(K >= 1);
  GPS_DEMAND(points.rows() >= 1 && points.cols() >= 1);
  GPS_DEMAND(points.allFinite());
  const int D = static_cast<int>(points.rows());
  const int N = static_cast<int>(points.cols());
  EmSummary summary;
  summary.reinitialised = !(options_.warm_start && fitted() && K == K_ && D == D_);
  Resize(D, N, K);
  ComputeDataMoments(points);
  if (summary.reinitialised) InitialiseByRandomAssignment(points);

  summary.objective.reserve(options_.em_max_iterations + 1);
  summary.cholesky_repairs += FactoriseCovariances();
  double objective = EStep(points, &summary.log_likelihood);
  summary.objective.push_back(objective);
  summary.evaluated_fraction = evaluated_fraction_;
  for (int it = 1; it <= options_.em_max_iterations; ++it) {
    MStep(points);
    summary.cholesky_repairs += FactoriseCovariances();
    const double next = EStep(points, &summary.log_likelihood);
    summary.objective.push_back(next);
    summary.iterations = it;
    summary.evaluated_fraction = evaluated_fraction_;
    // Gain per point below em_tolerance (see GmmOptions::em_tolerance). A negative change can only be
    // round-off because each M-step maximises J exactly, so it also counts as converged.
    const bool converged = next - objective <= options_.em_tolerance * N_;
    objective = next;
    if (converged) {
      summary.converged = true;
      break;
    }
  }
  // The factors in chol_ now belong to the final parameters; Inference() reuses them.
  return summary;
}

void Gmm::SetParameters(const Eigen::Ref<const Eigen::VectorXd>& log_weights,
                        const Eigen::Ref<const Eigen::MatrixXd>& means,
                        const std::vector<Eigen::MatrixXd>& covariances, int num_points) {
  const int K = static_cast<int>(log_weights.size());
  const int D = static_cast<int>(means.rows());
  GPS_DEMAND(K >= 1 && D >= 1 && num_points >= 1);
  GPS_DEMAND(means.cols() == K && static_cast<int>(covariances.size()) == K);
  GPS_DEMAND(log_weights.allFinite() && means.allFinite());
  for (const Eigen::MatrixXd& sigma : covariances) {
    GPS_DEMAND(sigma.rows() == D && sigma.cols() == D && sigma.allFinite());
  }
  Resize(D, num_points, K);
  log_pi_ = log_weights;
  mu_ = means;
  for (int k = 0; k < K; ++k) {
    sigma_[k] = covariances[k];
    chol_[k].compute(sigma_[k]);
    if (chol_[k].info() != Eigen::Success) {
      throw std::invalid_argument("Gmm::SetParameters: covariance " + std::to_string(k) +
                                  " is not positive definite");
    }
    half_log_det_(k) = chol_[k].matrixLLT().diagonal().array().log().sum();
    InvertFactor(k);
  }
  // The thresholds Update() would use for this N and K (ComputeDataMoments).
  const double N = static_cast<double>(num_points);
  prior_mass_ = options_.em_reboot_mass * N / K;
  negligible_responsibility_ = 1e-3 * kEpsilon * prior_mass_ / (4.0 * N * N);
  negligible_weight_ = 1e-3 * kEpsilon * prior_mass_ / (9.0 * K * N * (N + prior_mass_));
}

void Gmm::LogDensity(const Eigen::Ref<const Eigen::MatrixXd>& points, GmmInferenceWorkspace* ws,
                     Eigen::Ref<Eigen::VectorXd> log_density) const {
  GPS_DEMAND(fitted() && points.rows() == D_ && log_density.size() == points.cols());
  const Eigen::Index M = points.cols();
  ws->centered.resize(D_, M);
  ws->log_resp.resize(M, K_);
  ws->shifted.resize(M, K_);
  ws->row_max.resize(M);
  ws->row_sum.resize(M);
  ComponentLogDensities(points, &ws->centered, &ws->log_resp);
  ws->log_resp.rowwise() += log_pi_.transpose();
  RowSumExp(ws->log_resp, &ws->row_max, &ws->shifted, &ws->row_sum);
  RowLse(ws->log_resp, ws->row_max, ws->row_sum, log_density);
}

void Gmm::Inference(const Eigen::Ref<const Eigen::MatrixXd>& points, GmmInferenceWorkspace* ws,
                    NiwPrior* prior) const {
  GPS_DEMAND(fitted() && points.rows() == D_ && points.cols() >= 1);
  const Eigen::Index M = points.cols();
  ws->centered.resize(D_, M);
  ws->log_resp.resize(M, K_);
  ws->shifted.resize(M, K_);
  ws->row_max.resize(M);
  ws->row_sum.resize(M);
  ws->weights.resize(K_);
  ws->diff.resize(D_);
  // Responsibilities of each query point (log π included), averaged over the points:
  // w_k = (1/M) Σ_m exp(ℓ_mk + log π_k − lse_m) (reference `GMM.clusterwts`).
  ComponentLogDensities(points, &ws->centered, &ws->log_resp);
  ws->log_resp.rowwise() += log_pi_.transpose();
  RowSumExp(ws->log_resp, &ws->row_max, &ws->shifted, &ws->row_sum);
  // r_mk = exp(ℓ_mk + log π_k − lse_m) = shifted_mk / row_sum_m.
  ws->row_sum = ws->row_sum.cwiseInverse();
  ws->weights.noalias() = ws->shifted.transpose() * ws->row_sum;
  ws->weights /= ws->weights.sum();

  // Moments of the weighted mixture (reference `GMM.moments`, the symmetric form of its PR #73).
  // Clusters of negligible weight (see ComputeDataMoments) are skipped: below round-off.
  prior->mu0.resize(D_);
  prior->Phi.resize(D_, D_);
  prior->mu0.noalias() = mu_ * ws->weights;
  prior->Phi.setZero();
  for (int k = 0; k < K_; ++k) {
    const double w = ws->weights(k);
    if (w < negligible_weight_) continue;
    prior->Phi.triangularView<Eigen::Lower>() += w * sigma_[k];
    ws->diff = mu_.col(k) - prior->mu0;
    prior->Phi.selfadjointView<Eigen::Lower>().rankUpdate(ws->diff, w);
  }
  // Only the lower triangle holds the sums; Σ_k are symmetric, so mirror the lower part.
  CopyLowerToUpper(prior->Phi);
  const double Ng = static_cast<double>(N_);
  prior->m = 1.0;
  // Clamped at 0 so that N + n0 > 0 for any N ≥ 1 even when the GMM saw fewer than D + 2 points.
  prior->n0 = std::max(0.0, (Ng - 2.0 - D_) / Ng);
}

}  // namespace gps::dynamics
