#include "gps/mdgps/pretraining.h"

#include <Eigen/Cholesky>

namespace gps::mdgps {

control::PolicyFunction SourcePolicy(const DemonstrationSource& source,
                                     const sim::SimplifiedQuadcopter& plant, const sim::State& x0,
                                     int T, const Eigen::Vector3d& target, std::uint64_t seed,
                                     int m) {
  if (source.spec.kind == control::DemoKind::kRandom) {
    return control::LinearGaussianMeanPolicy(
        control::RandomSubPolicy(T, source.random_variance, seed, m));
  }
  const control::TiltPrioritizedController controller(source.spec.gains, plant.params());
  const Eigen::Vector3d p_ref = control::ControllerTarget(source.spec, target);
  if (source.spec.kind != control::DemoKind::kSquiggly) {
    return control::ControllerPolicy(controller, p_ref);
  }
  const control::Demonstration demo =
      control::MakeDemonstration(source.spec, plant, x0, T, target, seed, m);
  return [controller, p_ref, noise = demo.nominal_noise](const sim::State& x, int t) {
    return sim::Action(controller.Compute(x, p_ref) + noise.row(t).transpose());
  };
}

traj::TrajectorySamples NoisyRollouts(const sim::SimplifiedQuadcopter& plant,
                                      const control::PolicyFunction& policy, const sim::State& x0,
                                      int T, const Eigen::Vector3d& target, double variance,
                                      int count, std::uint64_t seed, const std::string& purpose,
                                      int m) {
  std::vector<control::Rollout> rollouts;
  rollouts.reserve(count);
  for (int r = 0; r < count; ++r) {
    RandomStream stream(seed, purpose + "/" + std::to_string(m) + "/" + std::to_string(r));
    const Eigen::MatrixXd noise = control::DrawInputNoise(T, variance, stream);
    rollouts.push_back(control::RunRollout(plant, policy, x0, T, target, noise));
  }
  return control::ToSamples(rollouts);
}

std::vector<Eigen::MatrixXd> SubPolicyPrecisions(const traj::LinearGaussianPolicy& policy) {
  std::vector<Eigen::MatrixXd> out(policy.T());
  for (int t = 0; t < policy.T(); ++t) {
    Eigen::LLT<Eigen::MatrixXd> llt(0.5 * (policy.cov[t] + policy.cov[t].transpose()));
    out[t] = llt.solve(Eigen::MatrixXd::Identity(policy.dU(), policy.dU()));
    out[t] = (0.5 * (out[t] + out[t].transpose())).eval();
  }
  return out;
}

}  // namespace gps::mdgps
