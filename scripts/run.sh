#!/usr/bin/env bash
# Installs what is needed, builds, and runs the main job (the README's main command):
# the square-trajectory simulation of the learning-based cascade. Results in out/square/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cmake --preset default >/dev/null
cmake --build --preset default -j "$(nproc)" --target tricopter-sim
./build/sim/tricopter-sim --scenario config/square.yaml --out out/square
