name: x
seeds: 1
experiments: {A: {set: {policy: {covariance: diagonal}, structure: {anchor_sub_policy: {first: 1, last: 9}}}}}
