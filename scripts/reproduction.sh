#!/usr/bin/env bash
# Regenerates docs/reproduction/ from one results store, runs/reproduction.db, holding seven sweeps:
#   thesis            sweeps/thesis.yaml: the 19 experiments x 5 seeds under the defaults
#   covariance-modes  sweeps/covariance-modes.yaml: E1, E3, E5 under every covariance mode of
#                     pi_theta, the per-condition global step rule and both step-multiplier caps
#                     (the stabilisation sweep)
#   squiggly-white    sweeps/squiggly-white.yaml: the squiggly experiments, white-noise reading
#   thesis-gains      sweeps/thesis-gains.yaml: E1 with the demonstrator's printed gains
#   thesis-cap10      sweeps/thesis.yaml with the step-multiplier cap of 10 (--name/--set variant)
#   deviations        sweeps/deviations.yaml: E1, E3, E5 under `diagonal` and the `global` step
#                     rule with the cap of 3, and E5, E6 with squiggly noise std 0.05 and 0.2
#   first-iteration   sweeps/first-iteration.yaml: E11, E12 under both readings of the vanilla
#                     start (structure.first_iteration)
# Sweeps share jobs with equal configurations (the stabilisation sweep's -max-step-3 points are
# jobs of the thesis sweep, its frozen points jobs of thesis-cap10), so each job runs once. A sweep that is not finished in the store is run
# (or continued) with `gpsfarm run` first: 230 jobs, about 2 h with 2 workers on 2 cores; a
# finished one adds nothing. Then `gpsfarm report --sweep` writes each report into
# runs/<sweep>-report/ and the files the document shows (SVG figures, CSV, tables.md, index.html)
# are copied to docs/reproduction/<sweep>/, among them seeds.csv, every seed's own numbers per
# iteration beside the medians of iterations.csv, and the SVG figures as index.html draws them;
# gnuplot's SVGs and PNGs, its scripts and plot data stay in runs/.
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

# regenerate NAME FILE [run options...] -- [report options...]
# NAME is the sweep's name in the store: the file's own, or the --name of a variant.
regenerate() {
  local name="$1" file="$2"
  shift 2
  local run_options=() report_extra=()
  while [[ $# -gt 0 && "$1" != "--" ]]; do run_options+=("$1"); shift; done
  [[ $# -gt 0 ]] && shift
  report_extra=("$@")
  (cd runs && "$gpsfarm" run "../sweeps/$file.yaml" "${run_options[@]}" --db reproduction.db \
     --out "$name-report")
  rm -rf "runs/$name-report"
  "$gpsfarm" report --db "$store" --sweep "$name" --out "runs/$name-report" \
    "${report_options[@]}" "${report_extra[@]}"
  local docs="docs/reproduction/$name"
  rm -rf "$docs"
  mkdir -p "$docs/figures"
  cp "runs/$name-report/"{index.html,tables.md,iterations.csv,seeds.csv,distances.csv,snapshot.csv,levels.csv} "$docs/"
  # The figures as the report's page draws them (small multiples, labelled minor tics); the
  # gnuplot print versions stay in runs/.
  cp "runs/$name-report/figures/page/"*.svg "$docs/figures/"
  # Unstable sampled trajectories per experiment, over all iterations and in the last ten.
  sqlite3 -header -markdown "$store" ".param set :sweep $name" ".read scripts/stability.sql" \
    > "$docs/stability.md"
}

# The control's final cost as a reference line (E11's, under the default start 14.6, would only
# stretch every axis).
regenerate thesis thesis -- --level-of RQ-CTRL
regenerate covariance-modes covariance-modes
regenerate squiggly-white squiggly-white
regenerate thesis-gains thesis-gains
# Each deviation from the faithful reading against the other defaults: the stabilisers under the
# cap of 3 and the squiggly noise amplitude (its default points are jobs of the thesis sweep).
regenerate deviations deviations
# RQ4 under both readings of the vanilla start (its as_configured points are jobs of the thesis
# sweep).
regenerate first-iteration first-iteration
# The thesis sweep under the step-multiplier cap of 10 that was the default before (same jobs as
# the stabilisation sweep's points for E1, E3, E5): the "before the cap" column of the document.
regenerate thesis-cap10 thesis --name thesis-cap10 --set step.max_step_mult=10 -- \
  --level-of RQ-CTRL
echo "docs/reproduction/ regenerated from $store"
