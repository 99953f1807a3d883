name: x
seeds: 1
experiments:
  A:
    grid: {policy.covqriance: [diagonal, frozen]}
