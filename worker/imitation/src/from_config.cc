// ExperimentConfig → ImitationOptions, and the one entry point that runs any algorithm: the only
// translation unit of gps::imitation that sees protobuf.

#include <stdexcept>
#include <string>

#include "gps/imitation/imitation.h"
#include "proto/experiment.pb.h"

namespace gps::imitation {

ImitationOptions FromConfig(const config::ExperimentConfig& config) {
  ImitationOptions o;
  o.base = mdgps::FromConfig(config);
  const int N = config.samples_per_condition();
  switch (config.algorithm()) {
    case config::ExperimentConfig::MDGPS:
      throw std::invalid_argument("algorithm: mdgps is not an imitation baseline");
    case config::ExperimentConfig::BC:
      o.algorithm = Algorithm::kBc;
      o.rollouts_per_condition =
          config.bc().rollouts_per_condition() > 0 ? config.bc().rollouts_per_condition() : N;
      o.noise_variance = config.bc().noise_variance();
      break;
    case config::ExperimentConfig::DAGGER:
      o.algorithm = Algorithm::kDagger;
      o.rollouts_per_condition = config.dagger().rollouts_per_condition() > 0
                                     ? config.dagger().rollouts_per_condition()
                                     : N;
      o.noise_variance = config.dagger().noise_variance();
      o.beta_decay = config.dagger().beta_decay();
      break;
  }
  std::string why;
  if (!o.IsValid(&why)) throw std::invalid_argument("configuration: " + why);
  return o;
}

ImitationOptions DefaultOptions(Algorithm algorithm) {
  config::ExperimentConfig config;
  config.set_algorithm(algorithm == Algorithm::kDagger ? config::ExperimentConfig::DAGGER
                                                       : config::ExperimentConfig::BC);
  return FromConfig(config);
}

mdgps::RunStatus RunExperiment(const config::ExperimentConfig& config, std::uint64_t seed,
                               const mdgps::MdgpsRun::Callback& on_iteration) {
  if (config.algorithm() == config::ExperimentConfig::MDGPS) {
    mdgps::MdgpsRun run(mdgps::FromConfig(config), seed);
    return run.Run(on_iteration);
  }
  ImitationRun run(FromConfig(config), seed);
  return run.Run(on_iteration);
}

}  // namespace gps::imitation
