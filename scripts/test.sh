#!/usr/bin/env bash
# Installs what is needed, builds everything and runs every test (the README's test command):
# the host build (build/), then the aarch64 Linux firmware build (build-aarch64/, tests under
# qemu-aarch64), then the bare-metal Cortex-M7 images (build-cortex-m7/, tests under
# qemu-system-arm; only the L-NMPC and the images' sources are cross-compiled), then the host tests again under AddressSanitizer and UBSan (build-asan/), then
# the fuzz targets (build-fuzz/: each fuzzes for NMPC_FUZZ_SECONDS, default 60, and replays its
# seeds and regressions).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --firmware --fuzz
preset=default
[ "${CI:-}" = "true" ] && preset=ci   # CI: warnings are errors
cmake --preset "$preset" >/dev/null
cmake --build --preset "$preset" -j "$(nproc)"
ctest --preset "$preset" -j "$(nproc)"
# A workflow takes no -j: ctest's parallelism comes from the environment.
cross=aarch64
[ "${CI:-}" = "true" ] && cross=aarch64-ci
CTEST_PARALLEL_LEVEL="$(nproc)" cmake --workflow --preset "$cross"
mcu=cortex-m7
[ "${CI:-}" = "true" ] && mcu=cortex-m7-ci
CTEST_PARALLEL_LEVEL="$(nproc)" cmake --workflow --preset "$mcu"
CTEST_PARALLEL_LEVEL="$(nproc)" cmake --workflow --preset asan
CTEST_PARALLEL_LEVEL="$(nproc)" cmake --workflow --preset fuzz
