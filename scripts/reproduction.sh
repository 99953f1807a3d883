#!/usr/bin/env bash
# Regenerates docs/reproduction/ from one results store, runs/reproduction.db, holding four sweeps:
#   thesis            sweeps/thesis.yaml: the 19 experiments x 5 seeds under the defaults
#   covariance-modes  sweeps/covariance-modes.yaml: E1, E3, E5 under every covariance mode of
#                     pi_theta and with the per-condition global step rule (the stabilisation sweep)
#   squiggly-white    sweeps/squiggly-white.yaml: the squiggly experiments, white-noise reading
#   thesis-gains      sweeps/thesis-gains.yaml: E1 vs E2 with the demonstrator's printed gains
# Sweeps share jobs with equal configurations (the covariance-modes sweep's diagonal points are
# the thesis sweep's jobs), so each job runs once. A sweep that is not finished in the store is run
# (or continued) with `gpsfarm run` first: about 180 jobs, 1.5-2 h with 2 workers on 2 cores; a
# finished one adds nothing. Then `gpsfarm report --sweep` writes each report into
# runs/<sweep>-report/ and the files the document shows (SVG figures, CSV, tables.md, index.html)
# are copied to docs/reproduction/<sweep>/; PNGs, gnuplot scripts and plot data stay in runs/.
#
# Usage: bash scripts/reproduction.sh        (after bash scripts/build.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
gpsfarm="$PWD/build/gpsfarm"
store=runs/reproduction.db
mkdir -p runs

# The report options of the document: snapshots at the iterations its tables quote, the cost level
# of finding 3 (vanilla MD-GPS at iteration 50 in the thesis, 3.58e-1) and the final cost of E11
# (vanilla without pre-training) in this run, and the global policy's own figures.
report_options=(--at 1 --at 5 --at 6 --at 10 --at 15 --at 20 --at 30 --at 41 --at 50
                --level 0.358 --policy-figures)

# regenerate SWEEP [extra report options...]
regenerate() {
  local sweep="$1"
  shift
  (cd runs && "$gpsfarm" run "../sweeps/$sweep.yaml" --db reproduction.db --out "$sweep-report")
  rm -rf "runs/$sweep-report"
  "$gpsfarm" report --db "$store" --sweep "$sweep" --out "runs/$sweep-report" \
    "${report_options[@]}" "$@"
  local docs="docs/reproduction/$sweep"
  rm -rf "$docs"
  mkdir -p "$docs/figures"
  cp "runs/$sweep-report/"{index.html,tables.md,iterations.csv,distances.csv,snapshot.csv,levels.csv} "$docs/"
  cp "runs/$sweep-report/figures/"*.svg "$docs/figures/"
  # Unstable sampled trajectories per experiment, over all iterations and in the last ten.
  sqlite3 -header -markdown "$store" ".param set :sweep $sweep" ".read scripts/stability.sql" \
    > "$docs/stability.md"
}

regenerate thesis --level-of RQ4-A --level-of RQ-CTRL
regenerate covariance-modes
regenerate squiggly-white
regenerate thesis-gains
echo "docs/reproduction/ regenerated from $store"
