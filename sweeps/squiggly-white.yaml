# The squiggly demonstrations of sweeps/thesis.yaml (E5 and E6, paper text) under
# the literal reading of their parameter s: white N(0, s I4) input noise per step
# (demonstrator.squiggly.noise: white). The default reading, `smoothed`, is in sweeps/thesis.yaml;
# docs/reproduction.md compares the two. RQ-CTRL is the same job as in sweeps/thesis.yaml.
name: squiggly-white
seeds: 5

defaults:
  iterations: 50
  samples_per_condition: 5
  conditions: {training: 4}

experiments:
  RQ-CTRL:
    paper: [E1, E8]
    label: "control: high-quality demonstrations, pre-training, default structure"
  RQ3-D-white:
    label: "squiggly demonstrations, white noise of variance 7.5"
    set:
      demonstrator.squiggly.noise: white
      demonstrations:
        sub_policy: {kind: squiggly, squiggly_variance: 7.5}
      pretraining:
        imitation: {kind: squiggly, squiggly_variance: 7.5}
  RQ3-E-white:
    label: "squiggly demonstrations, white noise of variance 15.0 (paper text)"
    set:
      demonstrator.squiggly.noise: white
      demonstrations:
        sub_policy: {kind: squiggly, squiggly_variance: 15.0}
      pretraining:
        imitation: {kind: squiggly, squiggly_variance: 15.0}

figures:
  fig5b-white:
    title: "Cost: high-quality (E1) and squiggly demonstrations, white-noise reading"
    kind: [cost, distance, unstable]
    experiments: [RQ-CTRL, RQ3-D-white, RQ3-E-white]
    iterations: [1, 16, 50]
