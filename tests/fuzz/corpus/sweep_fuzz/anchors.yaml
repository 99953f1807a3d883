name: anchors
seeds: &s [1, 3]
defaults: &d {iterations: 2}
experiments:
  A: {set: *d}
  B: {grid: {iterations: *s}}
