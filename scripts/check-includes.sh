#!/usr/bin/env bash
# Checks the include graph of the project's folders: worker/ and coordinator/ are
# siblings that do not include each other, and common/ includes nothing above it (worker/,
# coordinator/, app/). Greps every `#include "gps/..."` line and resolves the header to the folder
# that provides it (<folder>/include/gps/...). Prints every offending file:line and exits 1 if there
# is one; exit 0 otherwise. tests/ is not checked (its suites may reach anywhere).
set -euo pipefail
cd "$(dirname "$0")/.."

# The top-level folder (common, worker, coordinator, app) that provides header `gps/...`.
declare -A owner
while IFS= read -r header; do
  top="${header%%/*}"
  owner["${header#*/include/}"]="$top"
done < <(find common worker coordinator app -path '*/include/gps/*' -type f \( -name '*.h' -o -name '*.hpp' \) | sort)

status=0
while IFS= read -r match; do
  file="${match%%:*}"
  rest="${match#*:}"
  line="${rest%%:*}"
  text="${rest#*:}"
  header="$(sed -E 's/^[[:space:]]*#[[:space:]]*include[[:space:]]*"([^"]+)".*/\1/' <<<"$text")"
  from="${file%%/*}"
  to="${owner[$header]:-}"
  [[ -z "$to" || "$to" == "$from" ]] && continue
  bad=""
  case "$from:$to" in
    worker:coordinator | coordinator:worker) bad="$from/ must not include $to/" ;;
    common:worker | common:coordinator | common:app) bad="common/ must not include $to/" ;;
  esac
  if [[ -n "$bad" ]]; then
    echo "$file:$line: $bad: #include \"$header\"" >&2
    status=1
  fi
done < <(grep -rnE '^[[:space:]]*#[[:space:]]*include[[:space:]]*"gps/' common worker coordinator app \
           --include='*.h' --include='*.hpp' --include='*.cc' --include='*.cpp' || true)

if [[ $status -eq 0 ]]; then
  echo "check-includes: no include from worker/ into coordinator/ or back, none from common/ upwards"
fi
exit $status
