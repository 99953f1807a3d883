# docs/reproduction.md, finding 2: the white-noise reading of the squiggly demonstrations
# (demonstrator.squiggly.noise: white) at a tenth of the thesis's input-noise variances. At 7.5
# and 15.0 per step on F and the moments (sweeps/squiggly-white.yaml) most nominal squiggly
# demonstrations leave the 6 m ball, which the thesis does not report for E5; this shows a smaller
# white reading. RQ-CTRL here is the control of sweeps/thesis.yaml, the same job.
name: squiggly-scaled
seeds: 5

defaults:
  iterations: 50
  samples_per_condition: 5
  conditions: {training: 4}

experiments:
  RQ-CTRL:
    paper: [E1, E8]
    label: "control: high-quality demonstrations"
  RQ3-D-tenth:
    label: "squiggly demonstrations, white noise of variance 0.75 (a tenth of E5's)"
    set:
      demonstrator.squiggly.noise: white
      demonstrations:
        sub_policy: {kind: squiggly, squiggly_variance: 0.75}
      pretraining:
        imitation: {kind: squiggly, squiggly_variance: 0.75}
  RQ3-E-tenth:
    label: "squiggly demonstrations, white noise of variance 1.5 (a tenth of E6's)"
    set:
      demonstrator.squiggly.noise: white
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
