# The stabilisation sweep (docs/reproduction.md, "the global policy's covariance"): every
# experiment of sweeps/thesis.yaml under the covariance modes of pi_theta (proto/experiment.proto,
# policy.covariance), 5 seeds, 50 iterations. The default was chosen from it by one rule for all
# experiments: the reference's `diagonal` unless its runs contradict what the thesis observed, then
# the least invasive of `frozen` and `constant` that agrees. `full` (thesis eq. 5.25 as printed) is
# run for the three experiments the thesis reports no unstable trajectory for (E1, E3, E5).
# Generated from sweeps/thesis.yaml (same experiments and settings); keep the two in step.
name: covariance-modes
seeds: 5

defaults:
  iterations: 50
  samples_per_condition: 5
  conditions: {training: 4}

experiments:
  RQ-CTRL:
    label: "control: high-quality demonstrations, pre-training, default structure"
    grid: {policy.covariance: [diagonal, frozen, constant, full]}
  RQ2-A:
    label: "random sub-policy initialisation"
    set:
      demonstrations:
        sub_policy:
          kind: random
    grid: {policy.covariance: [diagonal, frozen, constant]}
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
    grid: {policy.covariance: [diagonal, frozen, constant, full]}
  RQ3-C:
    label: "1.00 m target-offset demonstrations"
    set:
      demonstrations:
        sub_policy:
          kind: target_offset
          target_offset_m: 1.0
      pretraining:
        imitation:
          kind: target_offset
          target_offset_m: 1.0
    grid: {policy.covariance: [diagonal, frozen, constant]}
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
    grid: {policy.covariance: [diagonal, frozen, constant, full]}
  RQ3-E:
    label: "squiggly demonstrations, variance 15.0 (paper text)"
    set:
      demonstrations:
        sub_policy:
          kind: squiggly
          squiggly_variance: 15.0
      pretraining:
        imitation:
          kind: squiggly
          squiggly_variance: 15.0
    grid: {policy.covariance: [diagonal, frozen, constant]}
  RQ3-E-table:
    label: "squiggly: 7.5 sub-policies, 15.0 pre-training targets (chapter-2 table)"
    set:
      demonstrations:
        sub_policy:
          kind: squiggly
          squiggly_variance: 7.5
      pretraining:
        imitation:
          kind: squiggly
          squiggly_variance: 15.0
    grid: {policy.covariance: [diagonal, frozen, constant]}
  RQ4-B:
    label: "no global-policy pre-training, default structure"
    set:
      pretraining.global_policy.enabled: false
    grid: {policy.covariance: [diagonal, frozen, constant]}
  RQ4-C:
    label: "no global-policy pre-training, delayed structure"
    set:
      pretraining.global_policy.enabled: false
      structure:
        anchor_sub_policy:
          first: 1
          last: 9
        sample_sub_policy:
          first: 1
          last: 19
    grid: {policy.covariance: [diagonal, frozen, constant]}
  RQ4-F:
    label: "global-policy pre-training, delayed structure"
    set:
      structure:
        anchor_sub_policy:
          first: 1
          last: 9
        sample_sub_policy:
          first: 1
          last: 19
    grid: {policy.covariance: [diagonal, frozen, constant]}
  RQ4-A:
    label: "no global-policy pre-training, vanilla MD-GPS"
    set:
      pretraining.global_policy.enabled: false
      structure:
        anchor_sub_policy:
          first: 0
          last: 0
        sample_sub_policy:
          first: 0
          last: 0
    grid: {policy.covariance: [diagonal, frozen, constant]}
  RQ4-D:
    label: "global-policy pre-training, vanilla MD-GPS"
    set:
      structure:
        anchor_sub_policy:
          first: 0
          last: 0
        sample_sub_policy:
          first: 0
          last: 0
    grid: {policy.covariance: [diagonal, frozen, constant]}
  RQ5-A:
    label: "no dynamics pre-training"
    set:
      pretraining.dynamics.enabled: false
    grid: {policy.covariance: [diagonal, frozen, constant]}
  RQ6-B:
    label: "demonstration-based cost in iterations 1-5"
    set:
      cost.demonstration_cost_iterations: 5
    grid: {policy.covariance: [diagonal, frozen, constant]}
  RQ6-C:
    label: "demonstration-based cost in iterations 1-10"
    set:
      cost.demonstration_cost_iterations: 10
    grid: {policy.covariance: [diagonal, frozen, constant]}
  RQ7-A:
    label: "adaptation factor 1.15"
    set:
      step:
        adaptation_factor: 1.15
    grid: {policy.covariance: [diagonal, frozen, constant]}
  RQ7-C:
    label: "adaptation factor 1.5"
    set:
      step:
        adaptation_factor: 1.5
    grid: {policy.covariance: [diagonal, frozen, constant]}
  RQ7-D:
    label: "adaptation factor 2.0"
    set:
      step:
        adaptation_factor: 2.0
    grid: {policy.covariance: [diagonal, frozen, constant]}
  RQ7-E:
    label: "adaptation factor 4.0"
    set:
      step:
        adaptation_factor: 4.0
    grid: {policy.covariance: [diagonal, frozen, constant]}

figures:
  RQ-CTRL:
    title: "RQ-CTRL by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ-CTRL]
  RQ2-A:
    title: "RQ2-A by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ2-A]
  RQ3-B:
    title: "RQ3-B by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ3-B]
  RQ3-C:
    title: "RQ3-C by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ3-C]
  RQ3-D:
    title: "RQ3-D by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ3-D]
  RQ3-E:
    title: "RQ3-E by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ3-E]
  RQ3-E-table:
    title: "RQ3-E-table by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ3-E-table]
  RQ4-B:
    title: "RQ4-B by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ4-B]
  RQ4-C:
    title: "RQ4-C by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ4-C]
  RQ4-F:
    title: "RQ4-F by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ4-F]
  RQ4-A:
    title: "RQ4-A by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ4-A]
  RQ4-D:
    title: "RQ4-D by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ4-D]
  RQ5-A:
    title: "RQ5-A by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ5-A]
  RQ6-B:
    title: "RQ6-B by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ6-B]
  RQ6-C:
    title: "RQ6-C by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ6-C]
  RQ7-A:
    title: "RQ7-A by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ7-A]
  RQ7-C:
    title: "RQ7-C by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ7-C]
  RQ7-D:
    title: "RQ7-D by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ7-D]
  RQ7-E:
    title: "RQ7-E by covariance mode of pi_theta"
    kind: [cost, unstable]
    experiments: [RQ7-E]
