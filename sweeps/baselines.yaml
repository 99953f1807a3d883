# Beyond the thesis: imitation baselines on the same demonstrations (docs/algorithm.md "Imitation
# baselines"; docs/reproduction.md "Imitation baselines and sample efficiency"). Behavioural
# cloning (BC) and DAgger train the same global policy (13 -> 200 -> 100 -> 4, ELU, the S-step's
# Adam) on the demonstrator's actions, beside MD-GPS with the same demonstrations: the control
# (RQ-CTRL, E1) and RQ3-B..E (E3-E6) of sweeps/thesis.yaml. Every iteration of every algorithm
# flies M x N = 4 x 5 = 20 rollouts; MD-GPS also flies 404 before iteration 1 (demonstrations,
# regression and pre-training rollouts), the baselines none. So the budgets first meet at about
# 420 rollouts: MD-GPS after iteration 1 (424), BC and DAgger after 21 (420), where the baselines
# stop; MD-GPS goes on to iteration 10 (604). Its first 10 iterations are those of its
# 50-iteration runs in sweeps/thesis.yaml (nothing before iteration 10 depends on the iteration
# count). Experiments are grouped by demonstration kind, so the queue finishes one kind (all three
# algorithms) before it starts the next. Compare with `gpsfarm report --x-axis rollouts`.
name: baselines
seeds: 5

defaults:
  iterations: 21                  # BC and DAgger: 21 x 20 = 420 rollouts
  samples_per_condition: 5
  conditions: {training: 4}

experiments:
  # ---- high-quality demonstrations: MD-GPS (as in sweeps/thesis.yaml, 10 iterations), BC, DAgger
  RQ-CTRL:
    paper: [E1, E8]
    label: "MD-GPS, high-quality demonstrations"
    set: {iterations: 10}          # 404 + 10 x 20 = 604 rollouts
  BC-CTRL:
    label: "BC, high-quality demonstrations"
    set: {algorithm: bc}
  DAGGER-CTRL:
    label: "DAgger, high-quality demonstrations"
    set: {algorithm: dagger}

  # ---- 0.25 m target-offset demonstrations: MD-GPS (as in sweeps/thesis.yaml, 10 iterations), BC, DAgger
  RQ3-B:
    paper: E3
    label: "MD-GPS, 0.25 m target-offset demonstrations"
    set:
      iterations: 10
      demonstrations:
        sub_policy: {kind: target_offset, target_offset_m: 0.25}
      pretraining:
        imitation: {kind: target_offset, target_offset_m: 0.25}
  BC-B:
    label: "BC, 0.25 m target-offset demonstrations"
    set:
      algorithm: bc
      demonstrations.sub_policy: {kind: target_offset, target_offset_m: 0.25}
  DAGGER-B:
    label: "DAgger, 0.25 m target-offset demonstrations"
    set:
      algorithm: dagger
      demonstrations.sub_policy: {kind: target_offset, target_offset_m: 0.25}

  # ---- 1.00 m target-offset demonstrations: MD-GPS (as in sweeps/thesis.yaml, 10 iterations), BC, DAgger
  RQ3-C:
    paper: E4
    label: "MD-GPS, 1.00 m target-offset demonstrations"
    set:
      iterations: 10
      demonstrations:
        sub_policy: {kind: target_offset, target_offset_m: 1.0}
      pretraining:
        imitation: {kind: target_offset, target_offset_m: 1.0}
  BC-C:
    label: "BC, 1.00 m target-offset demonstrations"
    set:
      algorithm: bc
      demonstrations.sub_policy: {kind: target_offset, target_offset_m: 1.0}
  DAGGER-C:
    label: "DAgger, 1.00 m target-offset demonstrations"
    set:
      algorithm: dagger
      demonstrations.sub_policy: {kind: target_offset, target_offset_m: 1.0}

  # ---- squiggly demonstrations, variance 7.5: MD-GPS (as in sweeps/thesis.yaml, 10 iterations), BC, DAgger
  RQ3-D:
    paper: E5
    label: "MD-GPS, squiggly demonstrations, variance 7.5"
    set:
      iterations: 10
      demonstrations:
        sub_policy: {kind: squiggly, squiggly_variance: 7.5}
      pretraining:
        imitation: {kind: squiggly, squiggly_variance: 7.5}
  BC-D:
    label: "BC, squiggly demonstrations, variance 7.5"
    set:
      algorithm: bc
      demonstrations.sub_policy: {kind: squiggly, squiggly_variance: 7.5}
  DAGGER-D:
    label: "DAgger, squiggly demonstrations, variance 7.5"
    set:
      algorithm: dagger
      demonstrations.sub_policy: {kind: squiggly, squiggly_variance: 7.5}

  # ---- squiggly demonstrations, variance 15.0: MD-GPS (as in sweeps/thesis.yaml, 10 iterations), BC, DAgger
  RQ3-E:
    paper: E6
    label: "MD-GPS, squiggly demonstrations, variance 15.0"
    set:
      iterations: 10
      demonstrations:
        sub_policy: {kind: squiggly, squiggly_variance: 15.0}
      pretraining:
        imitation: {kind: squiggly, squiggly_variance: 15.0}
  BC-E:
    label: "BC, squiggly demonstrations, variance 15.0"
    set:
      algorithm: bc
      demonstrations.sub_policy: {kind: squiggly, squiggly_variance: 15.0}
  DAGGER-E:
    label: "DAgger, squiggly demonstrations, variance 15.0"
    set:
      algorithm: dagger
      demonstrations.sub_policy: {kind: squiggly, squiggly_variance: 15.0}

figures:
  base-ctrl:
    title: "High-quality demonstrations: MD-GPS (E1), BC, DAgger"
    kind: [cost, unstable]
    experiments: [RQ-CTRL, BC-CTRL, DAGGER-CTRL]
  base-b:
    title: "0.25 m target offset: MD-GPS (E3), BC, DAgger"
    kind: [cost, unstable]
    experiments: [RQ3-B, BC-B, DAGGER-B]
  base-c:
    title: "1.00 m target offset: MD-GPS (E4), BC, DAgger"
    kind: [cost, unstable]
    experiments: [RQ3-C, BC-C, DAGGER-C]
  base-d:
    title: "Squiggly 7.5: MD-GPS (E5), BC, DAgger"
    kind: [cost, unstable]
    experiments: [RQ3-D, BC-D, DAGGER-D]
  base-e:
    title: "Squiggly 15.0: MD-GPS (E6), BC, DAgger"
    kind: [cost, unstable]
    experiments: [RQ3-E, BC-E, DAGGER-E]
