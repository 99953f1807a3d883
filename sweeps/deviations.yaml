# The deviations from the faithful reading, each against the defaults it sits among
# (docs/reproduction.md, "Each deviation against the others"). 5 seeds, 50 iterations, every
# other setting at its default (the step-multiplier cap of 3, `laplace` step rule, `frozen`
# covariance of pi_theta, `as_configured` vanilla start, smoothed squiggly noise of std 0.1):
#   - the stabilisers under the cap of 3: E1, E3 and E5 with the reference's `diagonal`
#     covariance of pi_theta, with `frozen` (the default: the same jobs as sweeps/thesis.yaml), and
#     with the per-condition `global` step rule (paper eq. 17) in place of `laplace`;
#   - the squiggly amplitude: E5 and E6 with the smoothed noise's std 0.05 and 0.2 beside the
#     default 0.1 (E6's default jobs are sweeps/thesis.yaml's too).
# Generated from sweeps/thesis.yaml (same settings for these experiments); keep the two in step.
name: deviations
seeds: 5

defaults:
  iterations: 50
  samples_per_condition: 5
  conditions: {training: 4}

experiments:
  # ---- the stabilisers under the cap of 3 ---------------------------------------------------
  RQ-CTRL:
    paper: [E1, E8]
    label: "control: high-quality demonstrations"
    grid: {policy.covariance: [diagonal, frozen]}
  RQ-CTRL-global-rule:
    label: "control, per-condition global step rule (paper eq. 17)"
    set: {step.rule: global}
  RQ3-B:
    paper: E3
    label: "0.25 m target-offset demonstrations"
    set:
      demonstrations:
        sub_policy: {kind: target_offset, target_offset_m: 0.25}
      pretraining:
        imitation: {kind: target_offset, target_offset_m: 0.25}
    grid: {policy.covariance: [diagonal, frozen]}
  RQ3-B-global-rule:
    label: "0.25 m target-offset demonstrations, per-condition global step rule"
    set:
      step.rule: global
      demonstrations:
        sub_policy: {kind: target_offset, target_offset_m: 0.25}
      pretraining:
        imitation: {kind: target_offset, target_offset_m: 0.25}
  RQ3-D:
    paper: E5
    label: "squiggly demonstrations, variance 7.5"
    set:
      demonstrations:
        sub_policy: {kind: squiggly, squiggly_variance: 7.5}
      pretraining:
        imitation: {kind: squiggly, squiggly_variance: 7.5}
    grid: {policy.covariance: [diagonal, frozen]}
  RQ3-D-global-rule:
    label: "squiggly demonstrations, variance 7.5, per-condition global step rule"
    set:
      step.rule: global
      demonstrations:
        sub_policy: {kind: squiggly, squiggly_variance: 7.5}
      pretraining:
        imitation: {kind: squiggly, squiggly_variance: 7.5}

  # ---- the squiggly amplitude (std of the smoothed noise; the default 0.1 above and below) ---
  RQ3-D-std:
    label: "squiggly demonstrations, variance 7.5, noise std"
    set:
      demonstrations:
        sub_policy: {kind: squiggly, squiggly_variance: 7.5}
      pretraining:
        imitation: {kind: squiggly, squiggly_variance: 7.5}
    grid: {demonstrator.squiggly.std: [0.05, 0.2]}
  RQ3-E-std:
    label: "squiggly demonstrations, variance 15.0, noise std"
    set:
      demonstrations:
        sub_policy: {kind: squiggly, squiggly_variance: 15.0}
      pretraining:
        imitation: {kind: squiggly, squiggly_variance: 15.0}
    grid: {demonstrator.squiggly.std: [0.05, 0.1, 0.2]}

figures:
  stabilisers-e1:
    title: "E1 (RQ-CTRL) under the cap of 3: covariance of pi_theta and step rule"
    kind: [cost, unstable]
    experiments: [RQ-CTRL, RQ-CTRL-global-rule]
  stabilisers-e3:
    title: "E3 (RQ3-B) under the cap of 3: covariance of pi_theta and step rule"
    kind: [cost, unstable]
    experiments: [RQ3-B, RQ3-B-global-rule]
  stabilisers-e5:
    title: "E5 (RQ3-D) under the cap of 3: covariance of pi_theta and step rule"
    kind: [cost, unstable]
    experiments: [RQ3-D, RQ3-D-global-rule]
  squiggly-std-e5:
    title: "E5 (squiggly 7.5): noise std 0.05 and 0.2 (0.1: RQ3-D frozen)"
    kind: [cost, unstable]
    experiments: [RQ3-D-std, RQ3-D]
  squiggly-std-e6:
    title: "E6 (squiggly 15.0): noise std 0.05, 0.1, 0.2"
    kind: [cost, unstable]
    experiments: [RQ3-E-std]
