#!/usr/bin/env bash
# The split cascade in the loop (firmware/README.md, "Split cascade"): the
# aarch64 flight program (NMHE + H-NMPC + allocation) under qemu-aarch64, the
# L-NMPC on the Cortex-M7 image l-nmpc-link under qemu-system-arm (mps2-an500;
# its UART0 on a QEMU chardev TCP server the flight computer connects to), the
# host simulator's CVODE plant in lock-step over the SITL protocol.
#
#   scripts/split_sitl.sh [--scenario FILE] [--out DIR] [--native] [--rti-scheme S]
#
# Builds what it needs (build/: tricopter-sim, tricopter-fc, l-nmpc-replay,
# nmpc-codegen; build-aarch64/: tricopter-fc, unless --native takes the
# host's; build-cortex-m7/: l-nmpc-link), flies the scenario (default
# config/square.yaml) in process and split, and prints both summaries, the
# position RMSE of the two (within 5 %), the link's figures (frames, CRC
# rejects, timeouts, round-trip time) and the acceptance checks
# (tests/firmware/split_sitl_test.py square). Work files in DIR (out/split-sitl).
set -euo pipefail
cd "$(dirname "$0")/.."
scenario=config/square.yaml out=out/split-sitl native=0 scheme=prepare_then_feedback
while [ $# -gt 0 ]; do
  case "$1" in
    --scenario) scenario="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --native) native=1; shift ;;
    --rti-scheme) scheme="$2"; shift 2 ;;
    -h|--help) sed -n '2,17p' "$0"; exit 0 ;;
    *) echo "split_sitl.sh: unknown option $1" >&2; exit 2 ;;
  esac
done

bash scripts/setup.sh --firmware
[ -f build/build.ninja ] || cmake --preset default >/dev/null
cmake --build --preset default -j "$(nproc)" --target tricopter-sim tricopter-fc l-nmpc-replay nmpc-codegen
if [ "$native" = 1 ]; then
  fc=build/firmware/tricopter-fc
else
  [ -f build-aarch64/build.ninja ] || cmake --preset aarch64 >/dev/null
  cmake --build --preset aarch64 -j "$(nproc)" --target tricopter-fc
  fc="qemu-aarch64 build-aarch64/firmware/tricopter-fc"
fi
[ -f build-cortex-m7/build.ninja ] || cmake --preset cortex-m7 >/dev/null
cmake --build --preset cortex-m7 -j "$(nproc)" --target l-nmpc-link

# The scenario as the test's "square" check flies it (its own file name is kept).
work="$out/$(basename "$scenario" .yaml)"
mkdir -p "$work"
python3 tests/firmware/split_sitl_test.py square --scenario "$scenario" --sim build/sim/tricopter-sim --fc "$fc" \
  --mcu-image build-cortex-m7/firmware/mcu/l-nmpc-link.elf --config config --work "$work" --rti-scheme "$scheme"
