#pragma once

// Wire messages a scripted worker sends in the farm tests (tests/farm): one iteration's results
// with every field a real worker fills (worker/results), shaped for a given configuration. The
// one place a test builds an IterationResult, so that a change of the message is made here once.

#include "proto/farm.pb.h"

namespace gps::testing {

/// Iteration `iteration` of a job with M = `conditions` training conditions, N =
/// `samples_per_condition` samples each and `held_out` test conditions: one ConditionResult per
/// condition with its N samples, one HeldOutResult per held-out condition, every phase once. The
/// numbers are plausible, not computed.
inline farm::IterationResult IterationResultFor(int iteration, int conditions,
                                                int samples_per_condition, int held_out) {
  farm::IterationResult r;
  r.set_iteration(iteration);
  r.set_sampler("sub");
  r.set_anchor("sub");
  for (int m = 0; m < conditions; ++m) {
    farm::ConditionResult* c = r.add_conditions();
    for (int n = 0; n < samples_per_condition; ++n) {
      c->add_sample_cost(0.5 + 0.01 * n);
      c->add_sample_unstable(false);
      c->add_sample_distance()->add_distance_m(1.0);
    }
    c->set_policy_cost(0.4);
    c->mutable_policy_distance()->add_distance_m(1.0);
    c->set_step_mult(1.0);
    c->set_epsilon(0.5);
    c->set_eta(1.0);
    c->set_kl(0.4);
    c->set_predicted_improvement(0.01);
    c->set_actual_improvement(0.01);
    c->set_predicted_cost(0.4);
    c->set_dual_converged(true);
    c->set_dual_iterations(3);
    c->set_c_step_status("converged");
  }
  for (int h = 0; h < held_out; ++h) {
    farm::HeldOutResult* t = r.add_test();
    t->set_cost(0.4);
    t->mutable_distance()->add_distance_m(1.0);
  }
  for (const char* phase : {"sample", "c_step", "s_step"}) {
    farm::PhaseSeconds* p = r.add_seconds();
    p->set_phase(phase);
    p->set_seconds(0.01);
  }
  return r;
}

}  // namespace gps::testing
