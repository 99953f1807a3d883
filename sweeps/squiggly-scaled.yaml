# docs/reproduction.md, finding 2: the squiggly demonstrations at a tenth of the thesis's input-noise
# variances. As specified (7.5 and 15.0 per step on F and the moments, quadcopter.md §5) most
# nominal squiggly demonstrations leave the 6 m ball, which the thesis does not report for E5; the
# thesis does not say how the noise is scaled against the inputs' ranges (|Mz| <= 3.2), so this
# shows the effect of a smaller, plausible reading. Demonstrator: the smooth gain set, as in the
# `thesis-smooth` variant of sweeps/thesis.yaml (RQ-CTRL here is that variant's control, same job).
name: squiggly-scaled
seeds: 5

defaults:
  iterations: 50
  samples_per_condition: 5
  conditions: {training: 4}
  demonstrator: {gains: smooth}

experiments:
  RQ-CTRL:
    paper: [E1, E8]
    label: "control: high-quality demonstrations (smooth gains)"
  RQ3-D-tenth:
    label: "squiggly demonstrations, variance 0.75 (a tenth of E5's)"
    set:
      demonstrations:
        sub_policy: {kind: squiggly, squiggly_variance: 0.75}
      pretraining:
        imitation: {kind: squiggly, squiggly_variance: 0.75}
  RQ3-E-tenth:
    label: "squiggly demonstrations, variance 1.5 (a tenth of E6's)"
    set:
      demonstrations:
        sub_policy: {kind: squiggly, squiggly_variance: 1.5}
      pretraining:
        imitation: {kind: squiggly, squiggly_variance: 1.5}

figures:
  fig5b-tenth:
    title: "Cost: high-quality (E1) and squiggly demonstrations at a tenth of the thesis's variances"
    kind: [cost, distance, unstable]
    experiments: [RQ-CTRL, RQ3-D-tenth, RQ3-E-tenth]
    iterations: [1, 16, 50]
