#!/usr/bin/env bash
# Installs what is needed, builds everything and runs every test (the README's test command):
# the host build (build/), then the aarch64 Linux firmware build (build-aarch64/, tests under
# qemu-aarch64).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --firmware
preset=default
[ "${CI:-}" = "true" ] && preset=ci   # CI: warnings are errors
cmake --preset "$preset" >/dev/null
cmake --build --preset "$preset" -j "$(nproc)"
ctest --preset "$preset" -j "$(nproc)"
# A workflow takes no -j: ctest's parallelism comes from the environment.
cross=aarch64
[ "${CI:-}" = "true" ] && cross=aarch64-ci
CTEST_PARALLEL_LEVEL="$(nproc)" cmake --workflow --preset "$cross"
