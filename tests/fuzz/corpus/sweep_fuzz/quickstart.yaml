# A small sweep to try the farm: the control and random initialisation (thesis RQ2, paper fig. 2-3)
# with 2 seeds and 10 iterations. Format: sweeps/README.md.
name: quickstart
seeds: 2

defaults:
  iterations: 10

experiments:
  # docs/experiments.md | RQ-CTRL | E1 = E8 | none |
  RQ-CTRL:
    paper: [E1, E8]
    label: "control: high-quality demonstrations"
  # docs/experiments.md | RQ2-A | E2 | sub-policies initialised randomly |
  RQ2-A:
    paper: E2
    label: "random sub-policy initialisation"
    set:
      demonstrations.sub_policy.kind: random

figures:
  cost:
    title: "Cost: demonstration-based vs random initialisation"
    kind: cost
    experiments: [RQ-CTRL, RQ2-A]
  unstable:
    title: "Unstable trajectories: demonstration-based vs random initialisation"
    kind: unstable
    experiments: [RQ-CTRL, RQ2-A]
