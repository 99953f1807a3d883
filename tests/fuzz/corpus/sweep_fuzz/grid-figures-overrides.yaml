name: grid.test-1
seeds: [0, 3, 7]
description: |
  a grid, dotted and nested keys, paper codes, figures and overrides
defaults:
  iterations: 4
  demonstrations:
    sub_policy: {kind: target_offset, target_offset_m: 0.5}
overrides:
  plant.horizon_steps: 40
experiments:
  CTRL:
    paper: [E1, E8]
    label: "control"
  STEP:
    paper: E2
    set:
      pretraining.global_policy.enabled: false
    grid:
      step.adaptation_factor: [1.15, 1.5]
      samples_per_condition: [3, 5]
figures:
  cost:
    title: "Cost"
    kind: cost
    experiments: [CTRL, STEP]
  distance:
    title: "Distance"
    kind: [distance, unstable]
    experiments: ["STEP@step.adaptation_factor=1.15,samples_per_condition=3"]
    iterations: [1, 4]
