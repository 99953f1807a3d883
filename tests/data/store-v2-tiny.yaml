# A store written by gpsfarm at f741b9c (schema version 2), kept as tests/data/store-v2-tiny.db so
# that newer builds are tested against a file of the landed format (tests/data/README.md).
name: store-v2-tiny
seeds: 1

defaults:
  iterations: 3
  policy.iterations: 20
  conditions.training: 2
  conditions.held_out: 1
  samples_per_condition: 2
  plant.horizon_steps: 20
  pretraining.global_policy.rollouts: 3
  pretraining.dynamics.rollouts: 3

experiments:
  CTRL:
    label: "control"
  RANDOM:
    label: "random sub-policy initialisation"
    set:
      demonstrations.sub_policy.kind: random

figures:
  tiny:
    title: "control vs random initialisation"
    kind: [cost, unstable, distance]
    experiments: [CTRL, RANDOM]
    iterations: [1, 3]
