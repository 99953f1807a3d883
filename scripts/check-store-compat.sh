#!/usr/bin/env bash
# Old against new on the same tiny sweep (tests/data/store-v2-tiny.yaml): what gpsfarm stores and
# what `gpsfarm train --jsonl` prints must be the same bytes apart from the fields the newer build
# adds (docs/store-schema.md, "Compatibility"). Wall times (the `seconds` of every phase, the
# store's received and attempt times) differ from run to run and are left out; nothing else is.
#
#   bash scripts/check-store-compat.sh OLD_GPSFARM NEW_GPSFARM
#
# OLD_GPSFARM is a build of an earlier commit (for the landed schema-2 store: a worktree of
# f741b9c built with `cmake --build build --target gpsfarm`). Needs sqlite3, python3, curl.
# Compares, each printed as one line "same: ..." or "DIFFERENT: ..." (exit 1 if any differs):
#   1. train --jsonl of one job, line by line, with the `seconds` object blanked;
#   2. the iterations' columns of both stores (everything but times);
#   3. every trajectory cost: the old store's trajectory_costs rows against the new store's JSON
#      cost columns;
#   4. every iteration of every job as the dashboard's /api/job shows it (conditions, costs,
#      counts, S-step losses, flags), the old binary on the old store against the new binary on
#      the new store, the new fields (policy_variance, policy_variance_mean, catch_up_s_step,
#      conditions' sample_unstable) removed;
#   5. the report's CSV files of both stores, the columns the new build adds removed (iterations.csv:
#      policy_variance_*, rollouts; distances, levels and snapshot.csv: rollouts);
#   6. the new build's report of the OLD store (read through its schema-2 path) against the old
#      build's report of it.
set -euo pipefail
[[ $# -eq 2 ]] || { sed -n '2,22p' "$0"; exit 2; }
old=$(realpath "$1")
new=$(realpath "$2")
cd "$(dirname "$0")/.."
sweep=tests/data/store-v2-tiny.yaml
work=$(mktemp -d)
pids=()
cleanup() {
  for pid in "${pids[@]}"; do kill "$pid" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT
status=0
verdict() {  # verdict NAME FILE_A FILE_B
  if cmp -s "$2" "$3"; then
    echo "same: $1 ($(wc -l <"$2") lines)"
  else
    echo "DIFFERENT: $1"
    diff "$2" "$3" | head -20 || true
    status=1
  fi
}

for side in old new; do
  bin=${!side}
  "$bin" run "$sweep" --workers 2 --db "$work/$side.db" --out "$work/$side-report" >"$work/$side-run.log" 2>&1
  "$bin" train "$sweep" --experiment CTRL --seed 0 --jsonl "$work/$side.jsonl" >/dev/null
  sed -E 's/"seconds":\{[^}]*\}/"seconds":{}/' "$work/$side.jsonl" >"$work/$side.jsonl.cmp"
done
verdict "train --jsonl" "$work/old.jsonl.cmp" "$work/new.jsonl.cmp"

columns="j.job_hex, i.attempt, i.iteration, i.sampler, i.anchor, i.sample_count, i.sample_unstable,
  i.policy_unstable, quote(i.test_unstable), quote(i.step_mult), quote(i.predicted_improvement),
  quote(i.actual_improvement), i.demonstration_cost, i.s_step, quote(i.s_step_loss_before),
  quote(i.s_step_loss_after)"
for side in old new; do
  sqlite3 "$work/$side.db" "SELECT $columns FROM iterations i JOIN jobs j USING(job_id) ORDER BY 1, 2, 3" \
    >"$work/$side.iterations"
done
verdict "stored iteration columns" "$work/old.iterations" "$work/new.iterations"

sqlite3 "$work/old.db" "SELECT j.job_hex, c.iteration, c.kind, c.idx, quote(c.cost)
  FROM trajectory_costs c JOIN jobs j USING(job_id) ORDER BY 1, 2, 3, 4" >"$work/old.costs"
sqlite3 "$work/new.db" "SELECT job_hex, iteration, kind, idx, quote(cost) FROM (
  SELECT j.job_hex, i.iteration, 'sample' AS kind, e.key AS idx, e.value AS cost
    FROM iterations i JOIN jobs j USING(job_id), json_each(i.sample_costs) e
  UNION ALL SELECT j.job_hex, i.iteration, 'policy', e.key, e.value
    FROM iterations i JOIN jobs j USING(job_id), json_each(i.policy_costs) e
  UNION ALL SELECT j.job_hex, i.iteration, 'test', e.key, e.value
    FROM iterations i JOIN jobs j USING(job_id), json_each(i.test_costs) e) ORDER BY 1, 2, 3, 4" \
  >"$work/new.costs"
verdict "stored trajectory costs" "$work/old.costs" "$work/new.costs"

# The dashboard's view of every job, old binary on the old store, new on the new.
for side in old new; do
  bin=${!side}
  "$bin" dashboard --db "$work/$side.db" --http 127.0.0.1:0 >"$work/$side-dashboard.log" 2>&1 &
  pids+=($!)
done
for side in old new; do
  url=""
  for _ in $(seq 100); do
    url=$(grep -o 'http://127.0.0.1:[0-9]*/' "$work/$side-dashboard.log" | head -1 || true)
    [[ -n "$url" ]] && break
    sleep 0.1
  done
  [[ -n "$url" ]] || { echo "no dashboard URL in $work/$side-dashboard.log"; exit 1; }
  for job in $(sqlite3 "$work/$side.db" "SELECT job_hex FROM jobs ORDER BY job_hex"); do
    curl -sf "${url}api/job?id=$job"
    echo
  done >"$work/$side.jobs.json"
done
python3 - "$work/old.jobs.json" "$work/new.jobs.json" <<'EOF'
import json, sys
added = {"policy_variance", "policy_variance_mean", "catch_up_s_step"}
timing = {"seconds", "phase_seconds"}
for path in sys.argv[1:]:
    with open(path + ".cmp", "w") as out:
        for line in open(path):
            job = json.loads(line)
            for it in job["iterations"]:
                for key in added | timing:
                    it.pop(key, None)
                for c in it["conditions"]:
                    c.pop("sample_unstable", None)
                out.write(json.dumps(it, sort_keys=True) + "\n")
EOF
verdict "dashboard iterations (every field of every condition)" "$work/old.jobs.json.cmp" "$work/new.jobs.json.cmp"

# The old build's columns of each file (the tiny sweep's names hold no comma, so cut is exact).
declare -A old_columns=([iterations]=1-25 [distances]=1-9 [levels]=1-7 [snapshot]=1-13)
cut -d, -f${old_columns[iterations]} "$work/new-report/iterations.csv" >"$work/new-report/iterations.csv.cmp"
verdict "report iterations.csv (the new policy_variance and rollouts columns removed)" \
  "$work/old-report/iterations.csv" "$work/new-report/iterations.csv.cmp"
for csv in distances levels snapshot; do
  [[ -f "$work/old-report/$csv.csv" ]] || continue
  cut -d, -f${old_columns[$csv]} "$work/new-report/$csv.csv" >"$work/new-report/$csv.csv.cmp"
  verdict "report $csv.csv (the new rollouts column removed)" "$work/old-report/$csv.csv" \
    "$work/new-report/$csv.csv.cmp"
done

"$new" report --db "$work/old.db" --out "$work/old-by-new" >/dev/null
cut -d, -f${old_columns[iterations]} "$work/old-by-new/iterations.csv" >"$work/old-by-new/iterations.csv.cmp"
verdict "the new build's report of the old store" "$work/old-report/iterations.csv" \
  "$work/old-by-new/iterations.csv.cmp"
cut -d, -f${old_columns[distances]} "$work/old-by-new/distances.csv" >"$work/old-by-new/distances.csv.cmp"
verdict "the new build's distances.csv of the old store" "$work/old-report/distances.csv" \
  "$work/old-by-new/distances.csv.cmp"
exit $status
