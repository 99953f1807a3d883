#!/usr/bin/env bash
# Builds the libFuzzer targets (tests/fuzz) in build-fuzz/ with clang,
# AddressSanitizer and UBSan, and runs each over its committed corpus (tests/fuzz/corpus/<target>/)
# and then on inputs it mutates from it.
#
#   bash scripts/fuzz.sh               the CI form: every target over its corpus, then a fixed number
#                                      of executions from a fixed seed (a regression test)
#   bash scripts/fuzz.sh 50000         the same with 50000 executions per target
#   bash scripts/fuzz.sh 600s          each target for 10 minutes (by hand)
#   bash scripts/fuzz.sh 600s store_fuzz   only the targets named
#
# New inputs the fuzzer finds go to build-fuzz/corpus/<target>/ (the committed corpus is only read;
# copy what is worth keeping after `-merge=1`), crashes to build-fuzz/artifacts/. Exit status 0 when
# every target ran clean, 1 when one crashed, leaked, hung or exhausted memory.
set -euo pipefail
cd "$(dirname "$0")/.."

budget="${1:-}"
shift || true
targets=("$@")
if [[ ${#targets[@]} -eq 0 ]]; then
  targets=(sweep_fuzz envelope_fuzz store_fuzz coordinator_fuzz http_fuzz)
fi

launcher=()
if command -v ccache > /dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
if [[ ! -f build-fuzz/CMakeCache.txt ]]; then
  # -O1 and line tables only: half the compile time of -O2 -g, and stack traces still name lines.
  cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE="-O1 -gline-tables-only" \
    -DCMAKE_CXX_COMPILER=clang++ -DGPS_FUZZ=ON -DGPS_BUILD_TESTS=OFF -DGPS_BUILD_BENCHMARKS=OFF \
    "${launcher[@]}" > /dev/null
fi
cmake --build build-fuzz -j"$(nproc)" --target "${targets[@]}"

# Executions per target in the CI form (the corpus first, then mutations): 15-60 s each on a
# 2-core machine.
declare -A ci_runs=([sweep_fuzz]=2000 [envelope_fuzz]=100000 [store_fuzz]=5000
                    [coordinator_fuzz]=600 [http_fuzz]=5000)
# The targets that read their input through FuzzedDataProvider want long inputs from the start.
declare -A extra=([store_fuzz]=-len_control=0 [coordinator_fuzz]=-len_control=0)

status=0
mkdir -p build-fuzz/artifacts
for target in "${targets[@]}"; do
  mkdir -p "build-fuzz/corpus/$target"
  if [[ "$budget" == *s ]]; then
    limit=(-max_total_time="${budget%s}")
  else
    limit=(-runs="${budget:-${ci_runs[$target]}}" -seed=1)
  fi
  echo "fuzz.sh: $target ${limit[*]}"
  # -rss_limit_mb/-timeout: a memory blow-up or a hang is a finding like a crash.
  if ! "build-fuzz/tests/fuzz/$target" "${limit[@]}" ${extra[$target]:-} -rss_limit_mb=2048 \
      -timeout=20 -max_len=4096 -print_final_stats=1 -artifact_prefix="build-fuzz/artifacts/$target-" \
      "build-fuzz/corpus/$target" "tests/fuzz/corpus/$target" 2> "build-fuzz/$target.log"; then
    status=1
    echo "fuzz.sh: $target FAILED (build-fuzz/$target.log):"
    grep -A40 -m1 "ERROR: \|==ERROR\|runtime error\|deadly signal" "build-fuzz/$target.log" || tail -40 "build-fuzz/$target.log"
  fi
  grep -aE "^#[0-9]+[[:space:]]+(INITED|DONE)|stat::peak_rss_mb" \
    "build-fuzz/$target.log" | sed "s/^/  $target: /"
done
exit $status
