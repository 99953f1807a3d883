# The thesis's first figure pair (paper figs. 2-3: demonstration-based vs random initialisation)
# with the demonstrator's gains exactly as printed in table D.2 (demonstrator.gains: thesis). Its
# body-z rate loop (K_omega,z = 4900) is unstable at dt = 0.03, which is why the default gain set
# is `smooth` (docs/reproduction.md, "the demonstrator's gains").
name: thesis-gains
seeds: 5

defaults:
  iterations: 50
  samples_per_condition: 5
  conditions: {training: 4}
  demonstrator: {gains: thesis}

experiments:
  RQ-CTRL-thesis-gains:
    label: "control, table D.2 gains as printed"
  RQ2-A-thesis-gains:
    label: "random sub-policy initialisation (the gains do not matter; same settings otherwise)"
    set:
      demonstrations.sub_policy.kind: random

figures:
  fig2-thesis-gains:
    title: "Cost: demonstrations with the printed gains vs random initialisation"
    kind: [cost, unstable]
    experiments: [RQ-CTRL-thesis-gains, RQ2-A-thesis-gains]
