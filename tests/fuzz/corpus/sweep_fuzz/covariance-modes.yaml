# The stabilisation sweep (docs/reproduction.md, "the global policy's covariance" and "the
# step-size rule"), for the experiments the thesis reports no unstable trajectory for, 5 seeds, 50
# iterations, with the step multiplier capped at the reference implementation's generic default of
# 10 (step.max_step_mult, pinned below): E1 (RQ-CTRL) under every covariance mode of pi_theta
# (policy.covariance: diagonal, the reference's; frozen, the default; constant; full) and with the
# per-condition `global` step rule (paper eq. 17) in place of the default `laplace`; E3 (RQ3-B) and
# E5 (RQ3-D) under diagonal and frozen; and all three with the cap of 3 that every MD-GPS example of
# the reference uses (the `-max-step-3` experiments: the defaults, the same jobs as
# sweeps/thesis.yaml). The defaults were chosen from it by one rule for all experiments: the
# reference implementation's choice unless its runs contradict what the thesis observed, then the
# least invasive alternative that agrees. (The other experiments run under the defaults only, in
# sweeps/thesis.yaml: a 2-core machine runs about 65 jobs an hour.) Generated from
# sweeps/thesis.yaml (same settings for these experiments); keep the two in step.
name: covariance-modes
seeds: 5

defaults:
  iterations: 50
  samples_per_condition: 5
  conditions: {training: 4}
  step: {max_step_mult: 10}

experiments:
  RQ-CTRL:
    label: "control: high-quality demonstrations, pre-training, default structure"
    grid: {policy.covariance: [diagonal, frozen, constant, full]}
  RQ-CTRL-global-rule:
    label: "control: high-quality demonstrations, pre-training, default structure, per-condition global step rule (paper eq. 17)"
    set:
      step.rule: global
  RQ-CTRL-max-step-3:
    label: "control: high-quality demonstrations, pre-training, default structure, step multiplier at most 3 (the defaults)"
    set:
      step.max_step_mult: 3
  RQ3-B:
    label: "0.25 m target-offset demonstrations"
    set:
      demonstrations:
        sub_policy:
          kind: target_offset
          target_offset_m: 0.25
      pretraining:
        imitation:
          kind: target_offset
          target_offset_m: 0.25
    grid: {policy.covariance: [diagonal, frozen]}
  RQ3-B-max-step-3:
    label: "0.25 m target-offset demonstrations, step multiplier at most 3 (the defaults)"
    set:
      demonstrations:
        sub_policy:
          kind: target_offset
          target_offset_m: 0.25
      pretraining:
        imitation:
          kind: target_offset
          target_offset_m: 0.25
      step.max_step_mult: 3
  RQ3-D:
    label: "squiggly demonstrations, variance 7.5"
    set:
      demonstrations:
        sub_policy:
          kind: squiggly
          squiggly_variance: 7.5
      pretraining:
        imitation:
          kind: squiggly
          squiggly_variance: 7.5
    grid: {policy.covariance: [diagonal, frozen]}
  RQ3-D-max-step-3:
    label: "squiggly demonstrations, variance 7.5, step multiplier at most 3 (the defaults)"
    set:
      demonstrations:
        sub_policy:
          kind: squiggly
          squiggly_variance: 7.5
      pretraining:
        imitation:
          kind: squiggly
          squiggly_variance: 7.5
      step.max_step_mult: 3

figures:
  RQ-CTRL:
    title: "RQ-CTRL by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ-CTRL, RQ-CTRL-global-rule, RQ-CTRL-max-step-3]
  RQ3-B:
    title: "RQ3-B by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ3-B, RQ3-B-max-step-3]
  RQ3-D:
    title: "RQ3-D by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ3-D, RQ3-D-max-step-3]
