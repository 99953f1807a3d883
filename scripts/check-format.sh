#!/usr/bin/env bash
# Checks that every tracked C++ source is formatted as .clang-format says (clang-format 14, the
# Debian 12 version; other versions format a few constructs differently). `--fix` rewrites the
# files in place instead. Exits 1 and lists the files that differ.
set -euo pipefail
cd "$(dirname "$0")/.."
format=$(command -v clang-format-14 || true)
if [[ -z "$format" ]]; then
  echo "check-format: clang-format-14 not found (bash scripts/install-deps.sh installs it)" >&2
  exit 2
fi
mapfile -t files < <(git ls-files '*.cc' '*.h')
if [[ "${1:-}" == "--fix" ]]; then
  "$format" -i "${files[@]}"
  exit 0
fi
status=0
for f in "${files[@]}"; do
  if ! "$format" --dry-run -Werror "$f" > /dev/null 2>&1; then
    echo "check-format: $f differs from .clang-format (bash scripts/check-format.sh --fix)"
    status=1
  fi
done
[[ $status -eq 0 ]] && echo "check-format: ${#files[@]} files formatted as .clang-format says"
exit $status
