#!/usr/bin/env bash
# Runs the whole test suite (unit and multi-process farm tests) of an existing build in ./build.
# `ctest --test-dir build -L unit` runs only the fast in-process tests.
set -euo pipefail
cd "$(dirname "$0")/.."
ctest --test-dir build --output-on-failure -j"$(nproc)" "$@"
