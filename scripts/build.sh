#!/usr/bin/env bash
# Installs the Debian packages (idempotent) and builds the gpsfarm binary in ./build (Release,
# incremental). Only the binary: the test suite is built by scripts/test.sh, so the main job's first
# result does not wait for the tests to compile. Extra arguments go to cmake's configure step.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release "$@" > /dev/null
cmake --build build -j"$(nproc)" --target gpsfarm
