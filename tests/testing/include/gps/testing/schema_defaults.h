#pragma once

// The schema's defaults (proto/experiment.proto) of every option struct, for tests and benchmarks:
// the structs hold no defaults of their own (sweeps/README.md "One definition per setting"), so a test that needs
// "the default C-step" takes it from here and sets only what it varies. Link gps::schema_defaults.

#include "gps/base/smoothed_noise.h"
#include "gps/control/demonstration.h"
#include "gps/dynamics/dynamics_fit.h"
#include "gps/dynamics/gmm.h"
#include "gps/dynamics/gmm_prior.h"
#include "gps/dynamics/policy_fit.h"
#include "gps/mdgps/mdgps.h"
#include "gps/policy/global_policy.h"
#include "gps/traj/c_step.h"
#include "gps/traj/step_size.h"

namespace gps::testing {

/// mdgps::DefaultOptions(), computed once.
inline const mdgps::MdgpsOptions& SchemaDefaults() {
  static const mdgps::MdgpsOptions options = mdgps::DefaultOptions();
  return options;
}

inline NoiseOptions DefaultNoise() { return SchemaDefaults().noise; }
inline control::SubPolicyOptions DefaultSubPolicy() { return SchemaDefaults().sub_policy; }
/// The dynamics prior's (dynamics.prior.*); the policy prior's defaults are the same.
inline dynamics::GmmPriorOptions DefaultGmmPrior() { return SchemaDefaults().dynamics_prior; }
inline dynamics::GmmOptions DefaultGmm() { return SchemaDefaults().dynamics_prior.gmm; }
inline dynamics::DynamicsFitOptions DefaultDynamicsFit() { return SchemaDefaults().dynamics_fit; }
inline dynamics::PolicyFitOptions DefaultPolicyFit() { return SchemaDefaults().policy_fit; }
inline policy::GlobalPolicyOptions DefaultGlobalPolicy() { return SchemaDefaults().policy; }
inline traj::CStepOptions DefaultCStep() { return SchemaDefaults().c_step; }
inline traj::StepSizeOptions DefaultStepSize() { return SchemaDefaults().step; }

}  // namespace gps::testing
