#include "gps/dynamics/gaussian_fit.h"

#include <cmath>

#include "gps/base/check.h"

namespace gps::dynamics {

int MakePositiveDefinite(Eigen::MatrixXd* A, Eigen::LLT<Eigen::MatrixXd>* llt) {
  GPS_DEMAND(A->rows() == A->cols() && A->allFinite());
  llt->compute(*A);
  if (llt->info() == Eigen::Success) return 0;
  // Jitter relative to the matrix's scale, so it is negligible against its spread but large
  // enough to beat the round-off that made a PSD Schur complement indefinite.
  double jitter = 1e-12 * std::max(1.0, A->diagonal().cwiseAbs().mean());
  int retries = 0;
  while (llt->info() != Eigen::Success) {
    GPS_DEMAND(retries < 60);
    A->diagonal().array() += jitter;
    jitter *= 10.0;
    ++retries;
    llt->compute(*A);
  }
  return retries;
}

GaussianFitWorkspace::GaussianFitWorkspace(int D, int dA)
    : diff(D), cov_aa(dA, dA), gain_t(dA, D - dA), llt_a(dA), llt_b(D - dA) {
  GPS_DEMAND(0 < dA && dA < D);
}

void FitJointGaussian(const Eigen::Ref<const Eigen::MatrixXd>& points, const NiwPrior* prior,
                      GaussianFitWorkspace* ws, Eigen::Ref<Eigen::VectorXd> mean,
                      Eigen::Ref<Eigen::MatrixXd> cov) {
  const Eigen::Index D = points.rows();
  const Eigen::Index N_points = points.cols();
  GPS_DEMAND(N_points >= 1 && mean.size() == D && cov.rows() == D && cov.cols() == D);
  const double N = static_cast<double>(N_points);
  mean.noalias() = points.rowwise().sum() / N;
  ws->centered.resize(D, N_points);
  ws->centered.noalias() = points.colwise() - mean;
  cov.setZero();
  cov.selfadjointView<Eigen::Lower>().rankUpdate(ws->centered);  // N·S (biased scatter)
  if (prior != nullptr) {
    GPS_DEMAND(prior->mu0.size() == D && prior->Phi.rows() == D && N + prior->n0 > 0.0);
    // thesis eq. 5.2 / reference `gauss_fit_joint_prior`:
    // [N S + Φ + N m/(N + m) (ȳ − μ0)(ȳ − μ0)ᵀ] / (N + n0).
    cov += prior->Phi;
    ws->diff = mean - prior->mu0;
    if (prior->m > 0.0) {
      cov.selfadjointView<Eigen::Lower>().rankUpdate(ws->diff, N * prior->m / (N + prior->m));
    }
    cov /= (N + prior->n0);
  } else {
    cov /= N;
  }
  // Mirror the lower triangle: the result is exactly symmetric (sym() of the reference).
  for (Eigen::Index j = 0; j < D; ++j) {
    for (Eigen::Index i = 0; i < j; ++i) cov(i, j) = cov(j, i);
  }
}

int ConditionGaussian(const Eigen::Ref<const Eigen::VectorXd>& mean,
                      const Eigen::Ref<const Eigen::MatrixXd>& cov, int dA,
                      GaussianFitWorkspace* ws, Eigen::Ref<Eigen::MatrixXd> G,
                      Eigen::Ref<Eigen::VectorXd> g, Eigen::MatrixXd* cond_cov,
                      bool make_cond_cov_spd) {
  const int D = static_cast<int>(mean.size());
  const int dB = D - dA;
  GPS_DEMAND(cov.rows() == D && cov.cols() == D && G.rows() == dB && G.cols() == dA &&
             g.size() == dB && cond_cov->rows() == dB && cond_cov->cols() == dB);
  ws->cov_aa = cov.topLeftCorner(dA, dA);
  int retries = MakePositiveDefinite(&ws->cov_aa, &ws->llt_a);
  // Σ_aa⁻¹ Σ_ab by one Cholesky solve; G is its transpose (reference `gauss_fit_joint_prior`).
  ws->gain_t = cov.topRightCorner(dA, dB);
  ws->llt_a.solveInPlace(ws->gain_t);
  G = ws->gain_t.transpose();
  g = mean.tail(dB);
  g.noalias() -= G * mean.head(dA);
  // Σ_b|a = Σ_bb − Σ_ba Σ_aa⁻¹ Σ_ab, symmetrised through the lower triangle.
  *cond_cov = cov.bottomRightCorner(dB, dB);
  cond_cov->noalias() -= cov.bottomLeftCorner(dB, dA) * ws->gain_t;
  for (int j = 0; j < dB; ++j) {
    for (int i = 0; i < j; ++i) {
      const double s = 0.5 * ((*cond_cov)(i, j) + (*cond_cov)(j, i));
      (*cond_cov)(i, j) = s;
      (*cond_cov)(j, i) = s;
    }
  }
  if (make_cond_cov_spd) retries += MakePositiveDefinite(cond_cov, &ws->llt_b);
  return retries;
}

}  // namespace gps::dynamics
