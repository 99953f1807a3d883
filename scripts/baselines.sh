#!/usr/bin/env bash
# Regenerates docs/reproduction/baselines/ (docs/reproduction.md "Imitation baselines and sample
# efficiency") from one results store, runs/baselines.db, holding sweeps/baselines.yaml: MD-GPS
# with the demonstrations of RQ-CTRL and RQ3-B..E beside behavioural cloning and DAgger on the same
# demonstrators, 5 seeds each (75 jobs). An unfinished sweep is run (or continued) with
# `gpsfarm run` first; a finished one adds nothing. Then `gpsfarm report --x-axis rollouts` writes
# runs/baselines-report/, and the files the document shows (SVG figures, CSV, tables.md) are
# copied to docs/reproduction/baselines/, with the equal-budget table (budgets.md, budgets.csv)
# computed from iterations.csv by scripts/baselines_table.py.
#
# Usage: bash scripts/baselines.sh        (after bash scripts/build.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
gpsfarm="$PWD/build/gpsfarm"
mkdir -p runs
(cd runs && nice -n 5 "$gpsfarm" run ../sweeps/baselines.yaml --workers 2 --db baselines.db \
   --out baselines-report)
rm -rf runs/baselines-report
"$gpsfarm" report --db runs/baselines.db --sweep baselines --out runs/baselines-report \
  --x-axis rollouts --policy-figures --at 1 --at 10 --at 21 --at 30
docs=docs/reproduction/baselines
rm -rf "$docs"
mkdir -p "$docs/figures"
cp runs/baselines-report/{index.html,tables.md,iterations.csv,snapshot.csv} "$docs/"
cp runs/baselines-report/figures/*.svg "$docs/figures/"
python3 scripts/baselines_table.py "$docs/iterations.csv" "$docs/budgets.csv" > "$docs/budgets.md"
