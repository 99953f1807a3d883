#!/usr/bin/env bash
# Regenerates docs/reproduction/ (issue 5) from the three stores of the thesis sweep:
#   runs/thesis.db                  sweeps/thesis.yaml as committed (the spec's defaults: thesis gains)
#   runs/thesis-smooth.db           the same file, --set demonstrator.gains=smooth
#   runs/thesis-smooth-diagonal.db  and --set policy.covariance=diagonal (the reference's π_θ
#                                   covariance, which the thesis's code used)
#   runs/squiggly-scaled.db         sweeps/squiggly-scaled.yaml (squiggly demonstrations at a tenth
#                                   of the thesis's input-noise variances, smooth gains)
# A store that does not exist yet is produced first with `gpsfarm run` (about 20 min each with 2
# workers on a 2-core machine); an existing one is reused as it is (a finished sweep adds nothing).
# Then `gpsfarm report` writes each report into runs/<sweep>-report/ and the files the document
# shows (SVG figures, CSV, tables.md, index.html) are copied to docs/reproduction/<sweep>/; PNGs,
# gnuplot scripts and plot data stay in runs/ to keep the repository small.
#
# Usage: bash scripts/reproduction.sh        (after bash scripts/build.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
gpsfarm="$PWD/build/gpsfarm"
mkdir -p runs

# The report options of the document: snapshots at the iterations its tables quote, the cost level
# of finding 3 (vanilla MD-GPS at iteration 50 in the thesis, 3.58e-1) and the final cost of E11
# (vanilla without pre-training) in this run, and the global policy's own figures.
report_options=(--at 1 --at 5 --at 6 --at 10 --at 15 --at 20 --at 30 --at 50
                --level 0.358 --level-of RQ4-A --level-of RQ-CTRL --policy-figures)

# regenerate STORE SWEEP_FILE [run options...]
regenerate() {
  local name="$1" sweep="$2"
  shift 2
  if [[ ! -f "runs/$name.db" ]]; then
    (cd runs && "$gpsfarm" run "../$sweep" "$@" --db "$name.db" --out "$name-report")
  fi
  rm -rf "runs/$name-report"
  "$gpsfarm" report --db "runs/$name.db" --out "runs/$name-report" "${report_options[@]}"
  local docs="docs/reproduction/$name"
  rm -rf "$docs"
  mkdir -p "$docs/figures"
  cp "runs/$name-report/"{index.html,tables.md,iterations.csv,distances.csv,snapshot.csv,levels.csv} "$docs/"
  cp "runs/$name-report/figures/"*.svg "$docs/figures/"
}

regenerate thesis sweeps/thesis.yaml
regenerate thesis-smooth sweeps/thesis.yaml --name thesis-smooth --set demonstrator.gains=smooth
regenerate thesis-smooth-diagonal sweeps/thesis.yaml --name thesis-smooth-diagonal \
  --set demonstrator.gains=smooth --set policy.covariance=diagonal
regenerate squiggly-scaled sweeps/squiggly-scaled.yaml
echo "docs/reproduction/ regenerated from the stores in runs/"
