#!/usr/bin/env python3
"""The equal-budget table of docs/reproduction.md "Imitation baselines and sample efficiency".

Reads the report's iterations.csv of sweeps/baselines.yaml and, for every demonstration kind and
rollout budget, takes each algorithm's last iteration whose environment rollouts per run
(env_samples_per_run: pre-training and demonstration rollouts included) do not exceed the budget.
Writes the rows as CSV (argv[2]) and as a Markdown table (stdout): the global policy's median
cost and unstable share on the training and on the held-out conditions, seeds pooled.
Usage: baselines_table.py ITERATIONS_CSV OUT_CSV > OUT_MD
"""
import csv
import sys

KINDS = [("high quality", "RQ-CTRL", "BC-CTRL", "DAGGER-CTRL"),
         ("target offset 0.25 m", "RQ3-B", "BC-B", "DAGGER-B"),
         ("target offset 1.00 m", "RQ3-C", "BC-C", "DAGGER-C"),
         ("squiggly 7.5", "RQ3-D", "BC-D", "DAGGER-D"),
         ("squiggly 15.0", "RQ3-E", "BC-E", "DAGGER-E")]
ALGORITHMS = ["MD-GPS", "BC", "DAgger"]
# 100 and 200: the baselines alone (MD-GPS has not finished its 404 set-up rollouts); 424: MD-GPS
# after iteration 1; 604: MD-GPS after iteration 10, BC and DAgger after 30.
BUDGETS = [100, 200, 424, 604]


def main():
    rows = {}
    with open(sys.argv[1], newline="") as f:
        for r in csv.DictReader(f):
            rows.setdefault(r["experiment"], []).append(r)
    out = []
    for kind, *experiments in KINDS:
        for budget in BUDGETS:
            for algorithm, name in zip(ALGORITHMS, experiments):
                within = [r for r in rows.get(name, [])
                          if float(r["env_samples_per_run"]) <= budget]
                if not within:
                    status = "not started" if name in rows else "no data"
                    out.append([kind, budget, algorithm, status, "", "", "", "", "", ""])
                    continue
                r = max(within, key=lambda r: int(r["iteration"]))
                out.append([kind, budget, algorithm, r["iteration"], r["env_samples_per_run"],
                            r["seeds"], r["policy_cost_median"], r["policy_unstable_percent"],
                            r["test_cost_median"], r["test_unstable_percent"]])
    header = ["demonstrations", "budget", "algorithm", "iteration", "rollouts", "seeds",
              "policy_cost_median", "policy_unstable_percent", "test_cost_median",
              "test_unstable_percent"]
    with open(sys.argv[2], "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(out)

    def num(v, fmt):
        return format(float(v), fmt) if v != "" else "—"

    print("| demonstrations | budget | algorithm | iteration (rollouts) | π_θ cost, training "
          "| unstable, training | π_θ cost, held-out | unstable, held-out |")
    print("|---|---:|---|---:|---:|---:|---:|---:|")
    for r in out:
        it = f"{r[3]} ({r[4]})" if r[4] else r[3]
        print(f"| {r[0]} | {r[1]} | {r[2]} | {it} | {num(r[6], '.3f')} | "
              f"{num(r[7], '.0f')} % | {num(r[8], '.3f')} | {num(r[9], '.0f')} % |"
              .replace("— %", "—"))


if __name__ == "__main__":
    main()
