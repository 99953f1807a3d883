# Every experiment of the thesis (docs/experiments.md), 5 seeds, 50 iterations.
# Each experiment is the defaults of proto/experiment.proto (thesis table 4, appendix C) plus the
# overrides of its row. Format: sweeps/README.md. Inspect with `gpsfarm sweep show sweeps/thesis.yaml`.
name: thesis
seeds: 5                          # thesis C.1 "Number of seeds: 5"

defaults:
  iterations: 50                  # thesis C.1 "Training iterations: 50" (the .proto default)
  samples_per_condition: 5        # thesis C.1 "Number of trajectory samples: 5"
  conditions: {training: 4}       # thesis C.1 "Number of initial-conditions: 4"

experiments:
  # | RQ-CTRL | E1 = E8 | none (high-quality demonstrations, pre-training on, default structure, factor 1.33) |
  RQ-CTRL:
    paper: [E1, E8]
    label: "control: high-quality demonstrations, pre-training, default structure"

  # ---- RQ2: demonstration-based vs random sub-policy initialisation -------------------------
  # | RQ2-A | E2 | sub-policies initialised randomly |
  RQ2-A:
    paper: E2
    label: "random sub-policy initialisation"
    set:
      demonstrations:
        sub_policy: {kind: random}

  # ---- RQ3: sub-optimal demonstrations ------------------------------------------------------
  # "demonstrations (sub-policy init and global-policy pre-training targets)": the sub-policies
  # and the imitation policy that labels the global-policy pre-training data. The generating policy
  # of the pre-training rollouts stays the high-quality demonstration (thesis C.4/C.5 default; the
  # chapter-2 table names only the pre-training *target*).
  # | RQ3-B | E3 | demonstrations ... with 0.25 m target offset |
  RQ3-B:
    paper: E3
    label: "0.25 m target-offset demonstrations"
    set:
      demonstrations:
        sub_policy: {kind: target_offset, target_offset_m: 0.25}
      pretraining:
        imitation: {kind: target_offset, target_offset_m: 0.25}

  # | RQ3-C | E4 | the same with 1.00 m target offset |
  RQ3-C:
    paper: E4
    label: "1.00 m target-offset demonstrations"
    set:
      demonstrations:
        sub_policy: {kind: target_offset, target_offset_m: 1.0}
      pretraining:
        imitation: {kind: target_offset, target_offset_m: 1.0}

  # | RQ3-D | E5 | squiggly demonstrations, input-noise variance 7.5, for both |
  RQ3-D:
    paper: E5
    label: "squiggly demonstrations, variance 7.5"
    set:
      demonstrations:
        sub_policy: {kind: squiggly, squiggly_variance: 7.5}
      pretraining:
        imitation: {kind: squiggly, squiggly_variance: 7.5}

  # | RQ3-E | E6 | squiggly with variance 15.0 (paper text) |
  RQ3-E:
    paper: E6
    label: "squiggly demonstrations, variance 15.0 (paper text)"
    set:
      demonstrations:
        sub_policy: {kind: squiggly, squiggly_variance: 15.0}
      pretraining:
        imitation: {kind: squiggly, squiggly_variance: 15.0}

  # | RQ3-E | ... | the chapter-2 table says 7.5 for the sub-policies and 15.0 for the pre-training targets |
  RQ3-E-table:
    label: "squiggly: 7.5 sub-policies, 15.0 pre-training targets (chapter-2 table)"
    description: >-
      The thesis's chapter-2 table for RQ3-E; its paper text (E6) uses 15.0 for both.
    set:
      demonstrations:
        sub_policy: {kind: squiggly, squiggly_variance: 7.5}
      pretraining:
        imitation: {kind: squiggly, squiggly_variance: 15.0}

  # ---- RQ4: training structure and global-policy pre-training --------------------------------
  # | RQ4-B | E7 | no global-policy pre-training |
  RQ4-B:
    paper: E7
    label: "no global-policy pre-training, default structure"
    set:
      pretraining.global_policy.enabled: false

  # | RQ4-C | E9 | no pre-training; anchor = previous sub-policy in iterations 1-9; sample sub-policies in 1-19 |
  RQ4-C:
    paper: E9
    label: "no global-policy pre-training, delayed structure"
    set:
      pretraining.global_policy.enabled: false
      structure:
        anchor_sub_policy: {first: 1, last: 9}
        sample_sub_policy: {first: 1, last: 19}

  # | RQ4-F | E10 | pre-training; the same delayed structure as RQ4-C |
  RQ4-F:
    paper: E10
    label: "global-policy pre-training, delayed structure"
    set:
      structure:
        anchor_sub_policy: {first: 1, last: 9}
        sample_sub_policy: {first: 1, last: 19}

  # | RQ4-A | E11 | no pre-training; "vanilla": anchor = global policy and sampling with the global policy from iteration 1 |
  RQ4-A:
    paper: E11
    label: "no global-policy pre-training, vanilla MD-GPS"
    set:
      pretraining.global_policy.enabled: false
      structure:
        anchor_sub_policy: {first: 0, last: 0}   # never: anchor = global-policy linearisation
        sample_sub_policy: {first: 0, last: 0}   # never: sample pi_theta

  # | RQ4-D | E12 | pre-training; vanilla |
  RQ4-D:
    paper: E12
    label: "global-policy pre-training, vanilla MD-GPS"
    set:
      structure:
        anchor_sub_policy: {first: 0, last: 0}
        sample_sub_policy: {first: 0, last: 0}

  # ---- RQ5: dynamics pre-training ------------------------------------------------------------
  # | RQ5-A | - | no pre-training of the dynamics prior and models |
  RQ5-A:
    label: "no dynamics pre-training"
    set:
      pretraining.dynamics.enabled: false

  # ---- RQ6: demonstration-based cost ---------------------------------------------------------
  # | RQ6-B | - | demonstration-based cost in iterations 1-5 |
  RQ6-B:
    label: "demonstration-based cost in iterations 1-5"
    set:
      cost.demonstration_cost_iterations: 5

  # | RQ6-C | - | demonstration-based cost in iterations 1-10 |
  RQ6-C:
    label: "demonstration-based cost in iterations 1-10"
    set:
      cost.demonstration_cost_iterations: 10

  # ---- RQ7: KL step adaptation factor (RQ7-B, 1.33, is RQ-CTRL) --------------------------------
  # | RQ7-A | - | KL adaptation factor 1.15 |
  RQ7-A:
    label: "adaptation factor 1.15"
    set: {step: {adaptation_factor: 1.15}}
  # | RQ7-C | - | factor 1.5 |
  RQ7-C:
    label: "adaptation factor 1.5"
    set: {step: {adaptation_factor: 1.5}}
  # | RQ7-D | - | factor 2.0 |
  RQ7-D:
    label: "adaptation factor 2.0"
    set: {step: {adaptation_factor: 2.0}}
  # | RQ7-E | - | factor 4.0 |
  RQ7-E:
    label: "adaptation factor 4.0"
    set: {step: {adaptation_factor: 4.0}}

# The thesis's figures (docs/experiments.md "Figures"; captions of paper figs. 2-11 and report
# figs. 7.1-7.8). Distance plots at the thesis's iterations 0, 15 and 49, counted from 1 here.
figures:
  fig2:
    title: "Cost: demonstration-based (E1) vs random initialisation (E2)"
    kind: cost
    experiments: [RQ-CTRL, RQ2-A]
  fig3:
    title: "Unstable trajectories: E1 vs E2"
    kind: unstable
    experiments: [RQ-CTRL, RQ2-A]
  fig4:
    title: "Target distance: E1 vs E2"
    kind: distance
    experiments: [RQ-CTRL, RQ2-A]
    iterations: [1, 16, 50]
  fig5a:
    title: "Cost: high-quality (E1), 0.25 m (E3) and 1.00 m (E4) target-offset demonstrations"
    kind: cost
    experiments: [RQ-CTRL, RQ3-B, RQ3-C]
  fig5b:
    title: "Cost: high-quality (E1), squiggly 7.5 (E5) and 15.0 (E6) demonstrations"
    kind: cost
    experiments: [RQ-CTRL, RQ3-D, RQ3-E]
  fig6:
    title: "Target distance: E1, E3, E4"
    kind: distance
    experiments: [RQ-CTRL, RQ3-B, RQ3-C]
    iterations: [1, 16, 50]
  fig7:
    title: "Target distance: E1, E5, E6"
    kind: distance
    experiments: [RQ-CTRL, RQ3-D, RQ3-E]
    iterations: [1, 16, 50]
  fig8:
    # The caption: E1, E3 and E5 had no unstable trajectories, so the thesis shows E4 and E6 only.
    title: "Unstable trajectories: 1.00 m target offset (E4), squiggly 15.0 (E6)"
    kind: unstable
    experiments: [RQ3-C, RQ3-E]
  fig9:
    title: "Cost: training structure and pre-training (E7-E12)"
    kind: cost
    experiments: [RQ4-B, RQ-CTRL, RQ4-C, RQ4-F, RQ4-A, RQ4-D]
  fig10:
    title: "Target distance: E7-E12"
    kind: distance
    experiments: [RQ4-B, RQ-CTRL, RQ4-C, RQ4-F, RQ4-A, RQ4-D]
    iterations: [1, 16, 50]
  fig11:
    title: "Unstable trajectories: E7-E12"
    kind: unstable
    experiments: [RQ4-B, RQ-CTRL, RQ4-C, RQ4-F, RQ4-A, RQ4-D]
  fig7.1:
    title: "Cost: without (RQ5-A) and with (RQ-CTRL) dynamics pre-training"
    kind: cost
    experiments: [RQ5-A, RQ-CTRL]
  fig7.2:
    title: "Target distance: RQ5-A, RQ-CTRL"
    kind: distance
    experiments: [RQ5-A, RQ-CTRL]
    iterations: [1, 16, 50]
  fig7.3:
    title: "Unstable trajectories: RQ5-A, RQ-CTRL"
    kind: unstable
    experiments: [RQ5-A, RQ-CTRL]
  fig7.4:
    # No unstable-trajectory figure for RQ6: none of its runs had one (thesis, RQ6 results).
    title: "Cost: normal (RQ-CTRL) vs demonstration-based cost to iteration 5 (RQ6-B) and 10 (RQ6-C)"
    kind: cost
    experiments: [RQ-CTRL, RQ6-B, RQ6-C]
  fig7.5:
    title: "Target distance: RQ-CTRL, RQ6-B, RQ6-C"
    kind: distance
    experiments: [RQ-CTRL, RQ6-B, RQ6-C]
    iterations: [1, 16, 50]
  fig7.6:
    # The caption's "RQ7-B (1.30)" is the control's 1.33 (thesis C.3), as figs. 7.7 and 7.8 say.
    title: "Cost: KL adaptation factor 1.15, 1.33, 1.5, 2.0, 4.0"
    kind: cost
    experiments: [RQ7-A, RQ-CTRL, RQ7-C, RQ7-D, RQ7-E]
  fig7.7:
    title: "Target distance: adaptation factors"
    kind: distance
    experiments: [RQ7-A, RQ-CTRL, RQ7-C, RQ7-D, RQ7-E]
    iterations: [1, 16, 50]
  fig7.8:
    title: "Unstable trajectories: adaptation factors"
    kind: unstable
    experiments: [RQ7-A, RQ-CTRL, RQ7-C, RQ7-D, RQ7-E]
  # Not in the thesis: the chapter-2 variant of RQ3-E beside the paper's, so it is drawn somewhere.
  rq3-e-variants:
    title: "RQ3-E as the paper text (E6) and as the chapter-2 table (RQ3-E-table)"
    kind: [cost, distance, unstable]
    experiments: [RQ-CTRL, RQ3-D, RQ3-E, RQ3-E-table]
    iterations: [1, 16, 50]
