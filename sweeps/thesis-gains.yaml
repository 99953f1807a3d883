# The control experiment (E1) with the demonstrator's gains exactly as printed in table D.2
# (demonstrator.gains: thesis), to compare with RQ-CTRL of sweeps/thesis.yaml. Its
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

figures:
  fig2-thesis-gains:
    title: "Cost: the control with the printed demonstrator gains"
    kind: [cost, unstable]
    experiments: [RQ-CTRL-thesis-gains]
