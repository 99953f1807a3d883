#!/usr/bin/env bash
# Installs every Debian package gpsfarm needs to build, test and run. Idempotent: packages that are
# already present are left alone, so running it twice costs one `dpkg-query`.
set -euo pipefail

PACKAGES=(
  build-essential cmake pkg-config git
  libeigen3-dev                      # numerics
  libzmq3-dev cppzmq-dev             # farm transport
  libprotobuf-dev protobuf-compiler  # configuration and wire messages
  libsqlite3-dev sqlite3             # results store (+ the shell users query it with)
  libspdlog-dev libfmt-dev           # logging
  libgtest-dev libgmock-dev          # tests
  nlohmann-json3-dev                 # the dashboard's JSON API, reference test data
  libbenchmark-dev                   # benchmarks
  libyaml-cpp-dev                    # sweep files (line/column-aware YAML parser)
  libcli11-dev                       # command line
  gnuplot-nox                        # report figures (SVG, PNG)
  libsodium-dev                      # BLAKE2b job ids (libzmq already depends on it for CURVE)
  clang libclang-rt-14-dev           # fuzz targets: libFuzzer, ASan and UBSan runtimes (scripts/fuzz.sh)
  clang-format-14                    # scripts/check-format.sh (the version .clang-format is checked with)
  libmicrohttpd-dev                  # the web dashboard's HTTP server
  libcpp-httplib-dev                 # the dashboard tests' and benchmark's HTTP client
  slurm-wlm munge                    # tests/slurm: a one-node Slurm cluster (slurmctld, slurmd, sbatch ...)
  iproute2 nftables                  # tests/hosts: hosts as network namespaces, faults as drop rules
)
# The dashboard's real-browser tests (tests/dashboard/browser_test.py, browser_x_axis_test.py).
# GPS_NO_BROWSER=1 leaves them out where no test is built (docker/Dockerfile): Chromium is a few
# hundred MB.
if [ "${GPS_NO_BROWSER:-0}" != 1 ]; then
  PACKAGES+=(chromium chromium-driver python3-selenium)
fi

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages present"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
