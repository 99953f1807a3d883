#!/usr/bin/env bash
# Checks the include graph, between the top-level folders and inside them:
#   1. worker/ and coordinator/ are siblings that do not include each other, and common/ includes
#      nothing above it (worker/, coordinator/, app/);
#   2. inside the wings, each library (one folder with include/gps/<name>/, declared by
#      gps_add_library(<name> ... PUBLIC_DEPS ... PRIVATE_DEPS ...) in its CMakeLists.txt) includes
#      only its own headers and those of the libraries it lists as dependencies (gps::<name>, and
#      gps::proto for "proto/*.pb.h"): the dependency list is the library's list of what it may
#      include;
#   3. arrows the architecture forbids even when declared (the table `forbidden` below).
# Greps every `#include "gps/..."` and `#include "proto/..."` line. Prints every offending
# file:line and exits 1 if there is one; exit 0 otherwise. tests/ is not checked (its suites may
# reach anywhere).
set -euo pipefail
cd "$(dirname "$0")/.."

# Dependencies no library may declare, with the reason ("from to|why").
forbidden=(
  'server dashboard|the coordinator publishes its live state through a LiveStateSink (gps/server/live_state.h); app/ connects the dashboard to it'
  'dashboard server|the dashboard reads the store and the live snapshot (gps/live); it never links the coordinator process'
  'report store|the report takes plain data (gps/report/aggregate.h); readers of a store convert with gps/report_input'
  'store report|the store gives rows; its readers convert them to the report input with gps/report_input'
  'scheduler store|the scheduler decides from what it is given; the coordinator restores it'
)

# Library folder -> name, and name -> its declared dependencies (space-separated).
declare -A library_of_folder deps_of
while IFS= read -r cmake; do
  folder="$(dirname "$cmake")"
  # The gps_add_library(...) call, one line; names after gps:: are its dependencies.
  call="$(tr '\n' ' ' <"$cmake" | grep -oE 'gps_add_library\([^)]*\)' | head -n1 || true)"
  [[ -z "$call" ]] && continue
  name="$(sed -E 's/^gps_add_library\([[:space:]]*([A-Za-z0-9_]+).*/\1/' <<<"$call")"
  library_of_folder["$folder"]="$name"
  deps_of["$name"]=" $( (grep -oE 'gps::[A-Za-z0-9_]+' <<<"$call" || true) | sed 's/^gps:://' | tr '\n' ' ')"
done < <(git ls-files 'common/*/CMakeLists.txt' 'worker/*/CMakeLists.txt' \
           'coordinator/*/CMakeLists.txt' 'app/CMakeLists.txt')

# The top-level folder and the library that provide header `gps/...`.
declare -A top_of library_of
while IFS= read -r header; do
  folder="${header%%/include/*}"
  top_of["${header#*/include/}"]="${folder%%/*}"
  library_of["${header#*/include/}"]="${library_of_folder[$folder]:-}"
done < <(git ls-files 'common/*/include/gps/*' 'worker/*/include/gps/*' \
           'coordinator/*/include/gps/*' 'app/include/gps/*')

status=0
report() {
  echo "$1" >&2
  status=1
}

for entry in "${forbidden[@]}"; do
  why="${entry#*|}"
  pair="${entry%%|*}"
  from="${pair% *}"
  to="${pair#* }"
  if [[ "${deps_of[$from]:-}" == *" $to "* ]]; then
    report "library $from declares gps::$to: $why"
  fi
done

while IFS= read -r match; do
  file="${match%%:*}"
  rest="${match#*:}"
  line="${rest%%:*}"
  text="${rest#*:}"
  [[ "$text" =~ \"([^\"]+)\" ]] || continue
  header="${BASH_REMATCH[1]}"
  from_top="${file%%/*}"
  # The library folder of the including file: <top>/<name>/ (app/ is one library).
  if [[ "$from_top" == app ]]; then
    from_folder=app
  else
    below="${file#*/}"
    from_folder="$from_top/${below%%/*}"
  fi
  from_library="${library_of_folder[$from_folder]:-}"

  if [[ "$header" == proto/* ]]; then
    to_top="" to_library=proto
  else
    to_top="${top_of[$header]:-}"
    to_library="${library_of[$header]:-}"
    [[ -z "$to_top" ]] && continue  # not a project header (or a generated one)
  fi

  case "$from_top:$to_top" in
    worker:coordinator | coordinator:worker)
      report "$file:$line: $from_top/ must not include $to_top/: #include \"$header\"" ;;
    common:worker | common:coordinator | common:app)
      report "$file:$line: common/ must not include $to_top/: #include \"$header\"" ;;
  esac
  if [[ -n "$from_library" && "$to_library" != "$from_library" &&
        "${deps_of[$from_library]}" != *" $to_library "* ]]; then
    report "$file:$line: library $from_library includes $to_library without declaring gps::$to_library: #include \"$header\""
  fi
done < <(git grep -nE '^[[:space:]]*#[[:space:]]*include[[:space:]]*"(gps|proto)/' -- \
           'common/*' 'worker/*' 'coordinator/*' 'app/*' \
           ':(glob)**/*.h' ':(glob)**/*.hpp' ':(glob)**/*.cc' ':(glob)**/*.cpp' || true)

if [[ $status -eq 0 ]]; then
  echo "check-includes: no include from worker/ into coordinator/ or back, none from common/" \
       "upwards, and every library includes only what it declares"
fi
exit $status
