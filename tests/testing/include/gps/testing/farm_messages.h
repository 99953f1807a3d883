#pragma once

// Wire messages a scripted worker sends in the farm tests (tests/farm): one iteration's results
// with every field a real worker fills (gps::farm_worker::ToIterationResult), shaped for a given
// configuration. The one place a test builds an IterationResult, so that a change of the message
// is made here once.

#include <string>

#include "proto/farm.pb.h"

namespace gps::testing {

/// Iteration `iteration` of a job with M = `conditions` training conditions, N =
/// `samples_per_condition` samples each and `held_out` test conditions: M·N sample costs, M
/// policy costs and per-condition values, `held_out` test costs, every phase once. The numbers
/// are plausible, not computed.
inline farm::IterationResult IterationResultFor(int iteration, int conditions,
                                                int samples_per_condition, int held_out) {
  farm::IterationResult r;
  r.set_iteration(iteration);
  r.set_sampler("sub");
  r.set_anchor("sub");
  for (int i = 0; i < conditions * samples_per_condition; ++i) {
    r.add_sample_cost(0.5 + 0.01 * i);
    r.add_sample_distance()->add_distance_m(1.0);
  }
  for (int m = 0; m < conditions; ++m) {
    r.add_policy_cost(0.4);
    r.add_policy_distance()->add_distance_m(1.0);
    r.add_step_mult(1.0);
    r.add_epsilon(0.5);
    r.add_eta(1.0);
    r.add_kl(0.4);
    r.add_predicted_improvement(0.01);
    r.add_actual_improvement(0.01);
    r.add_predicted_cost(0.4);
    r.add_dual_converged(true);
    r.add_dual_iterations(3);
    r.add_pd_fixes(0);
    r.add_dynamics_repairs(0);
    r.add_c_step_status("converged");
  }
  for (int h = 0; h < held_out; ++h) {
    r.add_test_cost(0.4);
    r.add_test_distance()->add_distance_m(1.0);
  }
  for (const char* phase : {"sample", "c_step", "s_step"}) {
    farm::PhaseSeconds* p = r.add_seconds();
    p->set_phase(phase);
    p->set_seconds(0.01);
  }
  return r;
}

}  // namespace gps::testing
