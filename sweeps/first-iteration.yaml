# The two readings of vanilla MD-GPS's first iteration (docs/reproduction.md, "RQ4: both readings
# of the vanilla start"). E11 (RQ4-A, no pre-training) and E12 (RQ4-D, pre-training) sample and
# anchor on pi_theta from iteration 1; `structure.first_iteration` says what iteration 1 does:
#   - as_configured (the default): the windows as written, so an untrained (E11) or pre-trained
#     (E12) pi_theta flies the first samples. These points are jobs of sweeps/thesis.yaml.
#   - sub_policies_then_catch_up: the reference implementation's start (its gps_main samples
#     pi_theta only after the first iteration): iteration 1 samples the initial sub-policies and
#     trains pi_theta on them before it is linearised.
# RQ-CTRL (E8, the delayed structure) is the comparison; it does not depend on the setting.
# Generated from sweeps/thesis.yaml (same settings for these experiments); keep the two in step.
name: first-iteration
seeds: 5

defaults:
  iterations: 50
  samples_per_condition: 5
  conditions: {training: 4}

experiments:
  RQ-CTRL:
    paper: [E1, E8]
    label: "control: high-quality demonstrations"
  RQ4-A:
    paper: E11
    label: "no global-policy pre-training, vanilla MD-GPS"
    set:
      pretraining.global_policy.enabled: false
      structure:
        anchor_sub_policy: {first: 0, last: 0}   # never: anchor = global-policy linearisation
        sample_sub_policy: {first: 0, last: 0}   # never: sample pi_theta
    grid: {structure.first_iteration: [as_configured, sub_policies_then_catch_up]}
  RQ4-D:
    paper: E12
    label: "global-policy pre-training, vanilla MD-GPS"
    set:
      structure:
        anchor_sub_policy: {first: 0, last: 0}
        sample_sub_policy: {first: 0, last: 0}
    grid: {structure.first_iteration: [as_configured, sub_policies_then_catch_up]}

figures:
  first-iteration-e11:
    title: "E11 (RQ4-A, no pre-training): the two readings of the vanilla start"
    kind: [cost, unstable]
    experiments: [RQ-CTRL, RQ4-A]
  first-iteration-e12:
    title: "E12 (RQ4-D, pre-training): the two readings of the vanilla start"
    kind: [cost, unstable]
    experiments: [RQ-CTRL, RQ4-D]
