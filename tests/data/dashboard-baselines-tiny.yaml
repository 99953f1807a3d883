# The x-axis browser test's sweep (tests/dashboard/browser_x_axis_test.py): one MD-GPS and one BC
# job made small (2 training conditions x 3 samples, 40 steps) so that both finish in seconds. The
# budgets are what the test checks on the figures' rollouts axis: MD-GPS flies 2 x (1 + 3)
# demonstration and regression rollouts, 2 x 5 dynamics and 2 x 5 global-policy pre-training
# rollouts (28) before iteration 1, BC none; every iteration of both flies 2 x 3 = 6. So MD-GPS's
# iteration i lies at 28 + 6 i rollouts, BC's at 6 i. Format: sweeps/README.md.
name: baselines-tiny
seeds: 1

defaults:
  iterations: 4
  policy.iterations: 50
  conditions.training: 2
  conditions.held_out: 2
  samples_per_condition: 3
  plant.horizon_steps: 40
  demonstrations.regression_rollouts: 3
  pretraining.global_policy.rollouts: 5
  pretraining.dynamics.rollouts: 5

experiments:
  MD:
    label: "MD-GPS, high-quality demonstrations"
  BC:
    label: "BC, high-quality demonstrations"
    set: {algorithm: bc}

figures:
  budgets:
    title: "MD-GPS and BC on one axis"
    kind: [cost, unstable]
    experiments: [MD, BC]
