#!/usr/bin/env bash
# The ODR check of the policy network's per-level kernels (common/policy/src/mlp_kernels.h):
# every symbol a level's object file defines with external linkage (strong or weak — the weak ones
# are the inline template instantiations the linker would otherwise merge across objects) must
# carry that level's name, so no code of one level can stand in for another level's or for the
# rest of the program's. The one exception is DW.ref.__gxx_personality_v0, a data word (the address
# of the C++ runtime's exception personality routine), the same in every object and never code.
#
# With --linked OBJDUMP BINARY TAG... (x86-64 only) it also checks the result of the link: every
# function of BINARY whose code uses a 256- or 512-bit register (%ymm, %zmm: AVX and later) must
# carry one of the TAGs, i.e. belong to a level above the baseline.
#
# usage: check_level_symbols.sh NM TAG=OBJECT... [--expect-violation TAG=OBJECT]
#                               [--linked OBJDUMP BINARY TAG...]
# Exit 0 if every TAG=OBJECT passes, every --expect-violation object fails (the control object,
# which proves that the check can fail) and the linked binary passes; 1 otherwise, listing the
# offending symbols.
set -euo pipefail
nm_tool="$1"
shift
status=0

violations() {  # TAG OBJECT → the offending symbols, one per line
  "$nm_tool" --defined-only --extern-only "$2" | awk '{print $NF}' |
    grep -v -e "$1" -e '^DW\.ref\.__gxx_personality_v0$' || true
}

linked=()
args=()
while [[ $# -gt 0 ]]; do
  if [[ "$1" == "--linked" ]]; then
    shift
    linked=("$@")
    break
  fi
  args+=("$1")
  shift
done

expect_violation=0
for arg in "${args[@]}"; do
  if [[ "$arg" == "--expect-violation" ]]; then
    expect_violation=1
    continue
  fi
  tag="${arg%%=*}"
  object="${arg#*=}"
  [[ -f "$object" ]] || { echo "no object file $object" >&2; exit 1; }
  bad="$(violations "$tag" "$object")"
  count="$(grep -c . <<<"$bad" || true)"
  defined="$("$nm_tool" --defined-only --extern-only "$object" | grep -c . || true)"
  if [[ $expect_violation -eq 1 ]]; then
    if [[ $count -eq 0 ]]; then
      echo "FAIL: control object $object shows no symbol without '$tag': the check cannot fail" >&2
      status=1
    else
      echo "ok: control object $object: $count of $defined external symbols lack '$tag' (as expected)"
    fi
    expect_violation=0
  elif [[ $count -ne 0 ]]; then
    echo "FAIL: $object defines $count external symbols without '$tag':" >&2
    "$nm_tool" -C --defined-only --extern-only "$object" | grep -v -e "$tag" \
      -e 'DW\.ref\.__gxx_personality_v0' | head -20 >&2
    status=1
  else
    echo "ok: $object: all $defined external symbols carry '$tag' (or are the personality pointer)"
  fi
done
if [[ ${#linked[@]} -ge 3 ]]; then
  objdump_tool="${linked[0]}"
  binary="${linked[1]}"
  tags=("${linked[@]:2}")
  pattern="$(IFS='|'; echo "${tags[*]}")"
  wide="$("$objdump_tool" -d --no-show-raw-insn "$binary" |
    awk '/^[0-9a-f]+ <.*>:$/ {fn = $2} /%[yz]mm/ {print fn}' | sort -u)"
  total="$(grep -c . <<<"$wide" || true)"
  stray="$(grep -v -E "$pattern" <<<"$wide" || true)"
  if [[ -n "$stray" ]]; then
    echo "FAIL: $binary: functions outside the levels $pattern use AVX registers:" >&2
    head -20 <<<"$stray" >&2
    status=1
  elif [[ $total -eq 0 ]]; then
    echo "FAIL: $binary: no function uses AVX registers: the levels' code is missing" >&2
    status=1
  else
    echo "ok: $binary: all $total functions that use %ymm/%zmm belong to $pattern"
  fi
fi
exit $status
