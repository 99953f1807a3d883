#!/usr/bin/env bash
# Builds everything in ./build (the test suites and the benchmark programs; configures ./build first
# if scripts/build.sh has not) and runs the whole test suite (unit and multi-process farm tests).
# Extra arguments go to ctest: `bash scripts/test.sh -L unit` runs only the fast in-process tests.
set -euo pipefail
cd "$(dirname "$0")/.."
if [[ ! -f build/CMakeCache.txt ]]; then
  cmake -S . -B build -DCMAKE_BUILD_TYPE=Release > /dev/null
fi
cmake --build build -j"$(nproc)"
ctest --test-dir build --output-on-failure -j"$(nproc)" "$@"
