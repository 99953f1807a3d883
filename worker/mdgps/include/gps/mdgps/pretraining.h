#pragma once

// The pieces of an MD-GPS run's setup that other tools reuse (tests/reference/export_run_inputs
// drives another implementation from the same start): a demonstration source as a policy, the
// noisy pre-training rollouts (paper III.D; thesis appendix C.4, C.5), and the precisions C_t⁻¹
// that weight the S-step's rows (thesis eq. 15).

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "gps/control/demonstration.h"
#include "gps/mdgps/mdgps.h"
#include "gps/sim/quadcopter.h"
#include "gps/traj/linear_gaussian.h"

namespace gps::mdgps {

/// A demonstration source as a time-indexed policy for condition m: the random sub-policy's mean,
/// or the demonstrator aimed at its p_ref. Squiggly sources replay the noise of their nominal
/// demonstration, so the policy is the demonstration itself: controller output plus the nominal's
/// input noise at step t.
control::PolicyFunction SourcePolicy(const DemonstrationSource& source,
                                     const sim::SimplifiedQuadcopter& plant, const sim::State& x0,
                                     int T, const Eigen::Vector3d& target, std::uint64_t seed,
                                     int m);

/// `count` rollouts of `policy` from x0 with N(0, variance I) input noise drawn from the streams
/// "<purpose>/<m>/<r>", r = 0..count−1.
traj::TrajectorySamples NoisyRollouts(const sim::SimplifiedQuadcopter& plant,
                                      const control::PolicyFunction& policy, const sim::State& x0,
                                      int T, const Eigen::Vector3d& target, double variance,
                                      int count, std::uint64_t seed, const std::string& purpose,
                                      int m);

/// C_t⁻¹ of every step of a TVLG policy, by Cholesky solves, symmetrised.
std::vector<Eigen::MatrixXd> SubPolicyPrecisions(const traj::LinearGaussianPolicy& policy);

}  // namespace gps::mdgps
