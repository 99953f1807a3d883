# The browser test's sweep (tests/dashboard/browser_test.py): real MD-GPS jobs made small (2 training
# conditions x 3 samples, 40 steps, 5 pre-training rollouts) so that 8 jobs of 20 iterations finish in
# well under a minute with 2 workers (about 20 s on a 2-core machine), in four waves, while the
# page watches cells go from queued to done and the figures grow. Format: sweeps/README.md.
name: dashboard-tiny
seeds: 4

defaults:
  iterations: 20
  policy.iterations: 50
  conditions.training: 2
  conditions.held_out: 2
  samples_per_condition: 3
  plant.horizon_steps: 40
  pretraining.global_policy.rollouts: 5
  pretraining.dynamics.rollouts: 5

experiments:
  CTRL:
    paper: [E1, E8]
    label: "control: high-quality demonstrations"
  RANDOM:
    paper: E2
    label: "random sub-policy initialisation"
    set:
      demonstrations.sub_policy.kind: random

figures:
  tiny:
    title: "Cost, unstable share and distance: control vs random initialisation"
    kind: [cost, unstable, distance]
    experiments: [CTRL, RANDOM]
    iterations: [1, 20]
