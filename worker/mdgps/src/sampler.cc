#include "gps/mdgps/sampler.h"

#include <cmath>
#include <stdexcept>

#include "gps/base/check.h"

namespace gps::mdgps {

std::string NoiseStreamName(std::string_view purpose, int iteration, int condition, int sample) {
  std::string name(purpose);
  name += '/';
  name += std::to_string(iteration);
  name += '/';
  name += std::to_string(condition);
  name += '/';
  name += std::to_string(sample);
  return name;
}

LinearGaussianSampler::LinearGaussianSampler(const traj::LinearGaussianPolicy& policy)
    : policy_(policy) {
  chol_.reserve(policy.T());
  for (int t = 0; t < policy.T(); ++t) {
    Eigen::LLT<Eigen::MatrixXd> llt(0.5 * (policy.cov[t] + policy.cov[t].transpose()));
    if (llt.info() != Eigen::Success) {
      throw std::invalid_argument("LinearGaussianSampler: covariance at step " + std::to_string(t) +
                                  " is not positive definite");
    }
    chol_.push_back(llt.matrixL());
  }
}

void LinearGaussianSampler::Act(int t, const Eigen::Ref<const Eigen::VectorXd>& x,
                                const Eigen::Ref<const Eigen::VectorXd>& noise,
                                Eigen::Ref<Eigen::VectorXd> u) const {
  GPS_DEMAND(t >= 0 && t < policy_.T());
  u = policy_.k[t];
  u.noalias() += policy_.K[t] * x;
  u.noalias() += chol_[t] * noise;
}

GlobalPolicySampler::GlobalPolicySampler(MeanFunction mean, Eigen::MatrixXd chol_cov)
    : mean_(std::move(mean)), chol_(std::move(chol_cov)) {
  GPS_DEMAND(mean_ != nullptr && chol_.rows() == chol_.cols());
}

void GlobalPolicySampler::Act(int /*t*/, const Eigen::Ref<const Eigen::VectorXd>& x,
                              const Eigen::Ref<const Eigen::VectorXd>& noise,
                              Eigen::Ref<Eigen::VectorXd> u) const {
  mean_(x, u);
  u.noalias() += chol_ * noise;
}

int SampleBatch::UnstableCount() const {
  int count = 0;
  for (bool flag : unstable) count += flag ? 1 : 0;
  return count;
}

void Rollout(const sim::SimplifiedQuadcopter& plant, const SamplingPolicy& policy,
             const sim::State& x0, const Eigen::Ref<const Eigen::MatrixXd>& noise,
             Eigen::Ref<Eigen::MatrixXd> X, Eigen::Ref<Eigen::MatrixXd> U) {
  const Eigen::Index T = X.rows();
  GPS_DEMAND(X.cols() == sim::kStateDim && U.cols() == sim::kActionDim);
  GPS_DEMAND(U.rows() == T && noise.rows() == T && noise.cols() == sim::kActionDim);
  sim::State x = x0;
  Eigen::VectorXd u(sim::kActionDim);
  Eigen::VectorXd xi(sim::kActionDim);  // contiguous copy of row t of the noise
  for (Eigen::Index t = 0; t < T; ++t) {
    X.row(t) = x.transpose();
    xi = noise.row(t).transpose();
    policy.Act(static_cast<int>(t), x, xi, u);
    U.row(t) = u.transpose();
    if (t + 1 < T) x = plant.Step(x, sim::Action(u));
  }
}

void ScoreBatch(const Eigen::Vector3d& target, double unstable_distance_m, SampleBatch* batch) {
  const int N = batch->N();
  const int T = batch->trajectories.T();
  batch->cost.resize(N, T);
  batch->distance.resize(N, T);
  batch->unstable.assign(N, false);
  for (int n = 0; n < N; ++n) {
    for (int t = 0; t < T; ++t) {
      const Eigen::Vector3d error = batch->trajectories.X[n].row(t).head<3>().transpose() - target;
      const double squared = error.squaredNorm();
      batch->cost(n, t) = squared / 3.0;  // docs/quadcopter.md "Conditions and cost"
      batch->distance(n, t) = std::sqrt(squared);
      // NaN distances count as unstable too (a diverged simulation).
      if (!(batch->distance(n, t) <= unstable_distance_m)) batch->unstable[n] = true;
    }
  }
}

SampleBatch SampleCondition(const sim::SimplifiedQuadcopter& plant, const SamplingPolicy& policy,
                            const sim::State& x0, int N, const RolloutSpec& spec,
                            std::uint64_t seed, std::string_view purpose, int iteration,
                            int condition) {
  GPS_DEMAND(N >= 1 && spec.T >= 1);
  SampleBatch batch;
  batch.trajectories = traj::TrajectorySamples(N, spec.T, sim::kStateDim, sim::kActionDim);
  Eigen::MatrixXd noise = Eigen::MatrixXd::Zero(spec.T, sim::kActionDim);
  NoiseGenerator generator(spec.T, sim::kActionDim, spec.noise);
  for (int n = 0; n < N; ++n) {
    if (spec.noisy) {
      RandomStream stream(seed, NoiseStreamName(purpose, iteration, condition, n));
      generator.Generate(&stream, noise);
    }
    Rollout(plant, policy, x0, noise, batch.trajectories.X[n], batch.trajectories.U[n]);
  }
  ScoreBatch(spec.target, spec.unstable_distance_m, &batch);
  return batch;
}

}  // namespace gps::mdgps
