name: bad
seeds: 0
experiments:
  A: {set: {iterations: -1, nonsense: 3}}
  A: {}
