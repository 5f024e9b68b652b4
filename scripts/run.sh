#!/usr/bin/env bash
# Installs what is needed, builds, and runs the main job (the README's main command).
# Until the square-trajectory simulation lands (issue #5), the main job is the
# generator: it regenerates every problem from config/ and prints what it wrote.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cmake --preset default >/dev/null
cmake --build --preset default -j "$(nproc)" --target nmpc-codegen
for problem in h_nmpc l_nmpc nmhe; do
  ./build/codegen/nmpc-codegen "config/$problem.yaml" -o "build/generated/$problem"
done
