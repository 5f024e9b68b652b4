#!/usr/bin/env bash
# Software in the loop: the aarch64 flight program under qemu-aarch64 against
# the host simulator's CVODE plant, in lock-step over UDP on 127.0.0.1.
#
#   scripts/sitl.sh [--scenario FILE] [--out DIR] [--native] [--realtime] [-- FC_OPTIONS...]
#
# Builds what it needs (the host simulator in build/, the aarch64 firmware in
# build-aarch64/; --native: the host's tricopter-fc instead), starts the
# firmware, flies the scenario (default config/square.yaml into out/sitl),
# stops the firmware and prints the simulator's summary table (plus the SITL
# link's and the firmware's figures, also in DIR/summary.json under "sitl").
set -euo pipefail
cd "$(dirname "$0")/.."
scenario=config/square.yaml out=out/sitl native=0 realtime=0 fc_options=()
while [ $# -gt 0 ]; do
  case "$1" in
    --scenario) scenario="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --native) native=1; shift ;;
    --realtime) realtime=1; shift ;;
    --) shift; fc_options=("$@"); break ;;
    -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
    *) echo "sitl.sh: unknown option $1" >&2; exit 2 ;;
  esac
done

if [ "$native" = 1 ]; then
  bash scripts/setup.sh
else
  bash scripts/setup.sh --firmware
fi
[ -f build/build.ninja ] || cmake --preset default >/dev/null
cmake --build --preset default -j "$(nproc)" --target tricopter-sim tricopter-fc
if [ "$native" = 1 ]; then
  fc=(build/firmware/tricopter-fc)
else
  [ -f build-aarch64/build.ninja ] || cmake --preset aarch64 >/dev/null
  cmake --build --preset aarch64 -j "$(nproc)" --target tricopter-fc
  fc=(qemu-aarch64 build-aarch64/firmware/tricopter-fc)
fi

port=$(python3 -c 'import socket; s=socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
mkdir -p "$out"
pace=lockstep sim_mode=()
[ "$realtime" = 1 ] && pace=timer sim_mode=(--sitl-realtime)
echo "sitl.sh: ${fc[*]} --sitl $port --pace $pace ${fc_options[*]}"
"${fc[@]}" --sitl "$port" --pace "$pace" --no-realtime --log "$out/fc_log.csv" "${fc_options[@]}" >"$out/fc.txt" 2>&1 &
fc_pid=$!
trap 'kill "$fc_pid" 2>/dev/null || true' EXIT
for _ in $(seq 100); do grep -q "listening on" "$out/fc.txt" 2>/dev/null && break; sleep 0.1; done
grep -q "listening on" "$out/fc.txt" || { cat "$out/fc.txt"; echo "sitl.sh: the firmware did not start" >&2; exit 1; }
build/sim/tricopter-sim --scenario "$scenario" --out "$out" --sitl "127.0.0.1:$port" "${sim_mode[@]}"
wait "$fc_pid" || true
trap - EXIT
echo
cat "$out/fc.txt"
