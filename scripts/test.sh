#!/usr/bin/env bash
# Installs what is needed, builds everything and runs every test (the README's test command).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
preset=default
[ "${CI:-}" = "true" ] && preset=ci   # CI: warnings are errors
cmake --preset "$preset" >/dev/null
cmake --build --preset "$preset" -j "$(nproc)"
ctest --preset "$preset" -j "$(nproc)"
