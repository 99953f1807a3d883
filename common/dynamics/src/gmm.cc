#include "gps/dynamics/gmm.h"

#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>

#include "gps/base/check.h"

namespace gps::dynamics {
namespace {

constexpr double kNegInf = -std::numeric_limits<double>::infinity();

// out(n) = log Σ_k exp(A(n, k)), column-major traversal; `row_max` is scratch of size rows.
// A row whose entries are all −∞ gives −∞, not NaN (reference §3.4).
void RowLogSumExp(const Eigen::MatrixXd& A, Eigen::VectorXd* row_max, Eigen::VectorXd* out) {
  const Eigen::Index rows = A.rows();
  row_max->head(rows) = A.rowwise().maxCoeff();
  out->head(rows).setZero();
  for (Eigen::Index k = 0; k < A.cols(); ++k) {
    for (Eigen::Index n = 0; n < rows; ++n) {
      const double m = (*row_max)(n);
      if (m != kNegInf) (*out)(n) += std::exp(A(n, k) - m);
    }
  }
  for (Eigen::Index n = 0; n < rows; ++n) {
    const double m = (*row_max)(n);
    (*out)(n) = (m == kNegInf) ? kNegInf : m + std::log((*out)(n));
  }
}

// Mirrors the lower triangle of a square matrix into its upper triangle.
void CopyLowerToUpper(Eigen::MatrixXd* A) {
  for (Eigen::Index j = 0; j < A->cols(); ++j) {
    for (Eigen::Index i = 0; i < j; ++i) (*A)(i, j) = (*A)(j, i);
  }
}

}  // namespace

bool GmmOptions::IsValid(std::string* why) const {
  auto fail = [why](const char* reason) {
    if (why != nullptr) *why = reason;
    return false;
  };
  if (max_iterations < 0) return fail("max_iterations must be >= 0");
  if (!(tolerance >= 0.0)) return fail("tolerance must be >= 0");
  if (!(covariance_jitter > 0.0)) return fail("covariance_jitter must be > 0 (keeps Σ_k SPD)");
  // f > 0 keeps the M-step defined for a cluster with no responsibility (N_k = 0).
  if (!(reboot_fraction > 0.0)) return fail("reboot_fraction must be > 0");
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
    half_log_det_.resize(K);
    prior_mean_.resize(D);
    prior_scatter_.resize(D, D);
    prior_scatter_chol_.resize(D, D);
    diff_.resize(D);
    trace_tmp_.resize(D, D);
  }
  // Eigen's resize() keeps the buffer when the size is unchanged: a full prior buffer (constant
  // N) reuses the same workspace every refit.
  centered_.resize(D, N);
  log_resp_.resize(N, K);
  row_lse_.resize(N);
  resp_.resize(N);
  assignment_.resize(N);
  D_ = D;
  K_ = K;
  N_ = N;
}

void Gmm::ComputeDataMoments(const Eigen::Ref<const Eigen::MatrixXd>& points) {
  const double N = static_cast<double>(N_);
  const double mean_cluster_size = N / K_;
  prior_mass_ = options_.reboot_fraction * mean_cluster_size;
  prior_mean_.noalias() = points.rowwise().sum() / N;
  centered_.noalias() = points.colwise() - prior_mean_;
  // Ψ = a·C + ε·N̄·I with C the (biased) data covariance.
  prior_scatter_.setZero();
  prior_scatter_.selfadjointView<Eigen::Lower>().rankUpdate(centered_, prior_mass_ / N);
  prior_scatter_.diagonal().array() += options_.covariance_jitter * mean_cluster_size;
  CopyLowerToUpper(&prior_scatter_);
  Eigen::LLT<Eigen::MatrixXd> llt(prior_scatter_);
  GPS_DEMAND(llt.info() == Eigen::Success);  // Ψ ⪰ ε·N̄·I by construction
  prior_scatter_chol_ = llt.matrixL();
}

void Gmm::FitCluster(const Eigen::Ref<const Eigen::MatrixXd>& points,
                     const Eigen::Ref<const Eigen::VectorXd>& resp, int k) {
  const double a = prior_mass_;
  const double Nk = resp.sum();
  // μ_k = (Σ_n r_nk y_n + a m₀) / (N_k + a): defined (= m₀) even for an empty cluster.
  mu_.col(k).noalias() = points * resp;
  mu_.col(k) += a * prior_mean_;
  mu_.col(k) /= (Nk + a);
  // Σ_k = (Σ_n r_nk (y_n − μ_k)(y_n − μ_k)ᵀ + a (μ_k − m₀)(μ_k − m₀)ᵀ + Ψ) / (N_k + a).
  // Centred points scaled by √r_nk, then one symmetric rank-N update (1/|cluster| scaling; the
  // reference's initial covariance uses 1/K instead).
  // Points with exactly zero responsibility (exp underflow; the common case once clusters are
  // tight) contribute nothing and are skipped, so the update costs D² per owned point.
  Eigen::Index owned = 0;
  for (Eigen::Index n = 0; n < points.cols(); ++n) {
    if (resp(n) == 0.0) continue;
    centered_.col(owned++) = std::sqrt(resp(n)) * (points.col(n) - mu_.col(k));
  }
  Eigen::MatrixXd& sigma = sigma_[k];
  sigma = prior_scatter_;
  sigma.selfadjointView<Eigen::Lower>().rankUpdate(centered_.leftCols(owned));
  diff_ = mu_.col(k) - prior_mean_;
  sigma.selfadjointView<Eigen::Lower>().rankUpdate(diff_, a);
  sigma /= (Nk + a);
  CopyLowerToUpper(&sigma);
}

void Gmm::InitialiseByRandomAssignment(const Eigen::Ref<const Eigen::MatrixXd>& points) {
  // Reference §3.1: each point to a uniformly drawn cluster (no k-means). An empty cluster gets
  // (m₀, Ψ/a) from the prior instead of the reference's NaN mean.
  for (int n = 0; n < N_; ++n) {
    assignment_[n] = static_cast<int>(rng_.UniformInt(static_cast<std::uint64_t>(K_)));
  }
  for (int k = 0; k < K_; ++k) {
    for (int n = 0; n < N_; ++n) resp_(n) = (assignment_[n] == k) ? 1.0 : 0.0;
    FitCluster(points, resp_, k);
  }
  log_pi_.setConstant(-std::log(static_cast<double>(K_)));
}

int Gmm::FactoriseCovariances() {
  int repairs = 0;
  for (int k = 0; k < K_; ++k) {
    chol_[k].compute(sigma_[k]);
    // Σ_k ⪰ ε·N̄/(N_k + a)·I by construction, so this only fires if round-off in extreme data
    // (huge offsets against ε) destroys definiteness; the repaired Σ_k becomes the parameter.
    double jitter = options_.covariance_jitter * std::max(1.0, sigma_[k].diagonal().mean());
    while (chol_[k].info() != Eigen::Success) {
      GPS_DEMAND(std::isfinite(jitter));
      sigma_[k].diagonal().array() += jitter;
      jitter *= 10.0;
      chol_[k].compute(sigma_[k]);
      ++repairs;
    }
    half_log_det_(k) = chol_[k].matrixLLT().diagonal().array().log().sum();
  }
  return repairs;
}

void Gmm::ComponentLogDensities(const Eigen::Ref<const Eigen::MatrixXd>& points,
                                Eigen::MatrixXd* centered, Eigen::MatrixXd* out) const {
  const double log_norm = 0.5 * D_ * std::log(2.0 * std::numbers::pi);
  for (int k = 0; k < K_; ++k) {
    // ℓ_nk = −(D/2) log 2π − Σ_i log L_ii − ½ ‖L⁻¹ (y_n − μ_k)‖²   (reference §3.2)
    centered->noalias() = points.colwise() - mu_.col(k);
    chol_[k].matrixL().solveInPlace(*centered);
    out->col(k).noalias() = -0.5 * centered->colwise().squaredNorm().transpose();
    out->col(k).array() -= half_log_det_(k) + log_norm;
  }
}

double Gmm::EStep(const Eigen::Ref<const Eigen::MatrixXd>& points, double* log_likelihood) {
  ComponentLogDensities(points, &centered_, &log_resp_);
  log_resp_.rowwise() += log_pi_.transpose();
  RowLogSumExp(log_resp_, &resp_, &row_lse_);
  *log_likelihood = row_lse_.sum();
  log_resp_.colwise() -= row_lse_;
  // Penalty Σ_k log p₀(μ_k, Σ_k): −a Σ log L_ii − ½ ‖L⁻¹ L_Ψ‖²_F − (a/2) ‖L⁻¹ (μ_k − m₀)‖².
  double penalty = 0.0;
  for (int k = 0; k < K_; ++k) {
    trace_tmp_ = prior_scatter_chol_;
    chol_[k].matrixL().solveInPlace(trace_tmp_);
    diff_ = mu_.col(k) - prior_mean_;
    chol_[k].matrixL().solveInPlace(diff_);
    penalty -= prior_mass_ * half_log_det_(k) + 0.5 * trace_tmp_.squaredNorm() +
               0.5 * prior_mass_ * diff_.squaredNorm();
  }
  return *log_likelihood + penalty;
}

void Gmm::MStep(const Eigen::Ref<const Eigen::MatrixXd>& points) {
  const double log_N = std::log(static_cast<double>(N_));
  for (int k = 0; k < K_; ++k) {
    resp_ = log_resp_.col(k).array().exp();
    const double Nk = resp_.sum();
    log_pi_(k) = std::log(Nk) - log_N;  // π_k = N_k / N (−∞ for a dead cluster: no NaN)
    FitCluster(points, resp_, k);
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

  summary.objective.reserve(options_.max_iterations + 1);
  summary.cholesky_repairs += FactoriseCovariances();
  double objective = EStep(points, &summary.log_likelihood);
  summary.objective.push_back(objective);
  for (int it = 1; it <= options_.max_iterations; ++it) {
    MStep(points);
    summary.cholesky_repairs += FactoriseCovariances();
    const double next = EStep(points, &summary.log_likelihood);
    summary.objective.push_back(next);
    summary.iterations = it;
    // Gain per point below tolerance (see GmmOptions::tolerance). A negative change can only be
    // round-off because each M-step maximises J exactly, so it also counts as converged.
    const bool converged = next - objective <= options_.tolerance * N_;
    objective = next;
    if (converged) {
      summary.converged = true;
      break;
    }
  }
  // The factors in chol_ now belong to the final parameters; Inference() reuses them.
  return summary;
}

void Gmm::LogDensity(const Eigen::Ref<const Eigen::MatrixXd>& points, GmmInferenceWorkspace* ws,
                     Eigen::Ref<Eigen::VectorXd> log_density) const {
  GPS_DEMAND(fitted() && points.rows() == D_ && log_density.size() == points.cols());
  const Eigen::Index M = points.cols();
  ws->centered.resize(D_, M);
  ws->log_resp.resize(M, K_);
  ws->row_lse.resize(M);
  ws->diff.resize(std::max<Eigen::Index>(M, D_));
  ComponentLogDensities(points, &ws->centered, &ws->log_resp);
  ws->log_resp.rowwise() += log_pi_.transpose();
  RowLogSumExp(ws->log_resp, &ws->diff, &ws->row_lse);
  log_density = ws->row_lse;
}

void Gmm::Inference(const Eigen::Ref<const Eigen::MatrixXd>& points, GmmInferenceWorkspace* ws,
                    NiwPrior* prior) const {
  GPS_DEMAND(fitted() && points.rows() == D_ && points.cols() >= 1);
  const Eigen::Index M = points.cols();
  ws->centered.resize(D_, M);
  ws->log_resp.resize(M, K_);
  ws->row_lse.resize(M);
  ws->diff.resize(std::max<Eigen::Index>(M, D_));
  ws->weights.resize(K_);
  // Responsibilities of each query point (log π included), then averaged over the points in log
  // space: log w_k = logsumexp_m log r_mk − log M (reference §2.2 step 1).
  ComponentLogDensities(points, &ws->centered, &ws->log_resp);
  ws->log_resp.rowwise() += log_pi_.transpose();
  RowLogSumExp(ws->log_resp, &ws->diff, &ws->row_lse);
  ws->log_resp.colwise() -= ws->row_lse;
  for (int k = 0; k < K_; ++k) ws->weights(k) = LogSumExp(ws->log_resp.col(k));
  ws->weights.array() -= std::log(static_cast<double>(M));
  ws->weights = ws->weights.array().exp();
  ws->weights /= ws->weights.sum();

  // Moments of the weighted mixture (reference §2.2 step 2, the symmetric form of PR #73).
  prior->mu0.resize(D_);
  prior->Phi.resize(D_, D_);
  prior->mu0.noalias() = mu_ * ws->weights;
  prior->Phi.setZero();
  for (int k = 0; k < K_; ++k) {
    const double w = ws->weights(k);
    if (w == 0.0) continue;
    prior->Phi += w * sigma_[k];
    ws->diff.head(D_) = mu_.col(k) - prior->mu0;
    prior->Phi.selfadjointView<Eigen::Lower>().rankUpdate(ws->diff.head(D_), w);
  }
  // Only the lower triangle holds the rank updates; Σ_k are symmetric, so mirror the lower part.
  for (Eigen::Index j = 0; j < D_; ++j) {
    for (Eigen::Index i = 0; i < j; ++i) prior->Phi(i, j) = prior->Phi(j, i);
  }
  const double Ng = static_cast<double>(N_);
  prior->m = 1.0;
  // Clamped at 0 so that N + n0 > 0 for any N ≥ 1 even when the GMM saw fewer than D + 2 points.
  prior->n0 = std::max(0.0, (Ng - 2.0 - D_) / Ng);
}

}  // namespace gps::dynamics
