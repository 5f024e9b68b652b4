#!/usr/bin/env bash
# Installs the build tree into a temporary prefix, builds tests/install against it, runs it;
# then checks that the installed libraries are portable (README: no -march=native).
set -euo pipefail
build=$1 src=$2
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cmake --install "$build" --prefix "$tmp/prefix" >/dev/null
cmake -S "$src" -B "$tmp/build" -G Ninja -DCMAKE_PREFIX_PATH="$tmp/prefix" >/dev/null
cmake --build "$tmp/build" >/dev/null
"$tmp/build/consumer"

# Instructions beyond the x86-64 baseline (SSE2) in the archives given: AVX and
# later are VEX/EVEX-encoded, mnemonics v* (verr/verw are baseline), registers
# %ymm/%zmm. Prints the first few.
beyond_baseline() {
  objdump -d --no-show-raw-insn "$@" | grep -E $':\t+v[a-z0-9]+|%[yz]mm' | grep -vE $':\t+ver[rw]' | head -3 || true
}
if [ "$(uname -m)" = x86_64 ] && command -v objdump >/dev/null; then
  installed=$(find "$tmp/prefix" -name '*.a' | sort)
  [ -n "$installed" ] || { echo "no installed library found"; exit 1; }
  found=$(beyond_baseline $installed)
  if [ -n "$found" ]; then
    echo "installed libraries use instructions beyond the x86-64 baseline:"
    echo "$found"
    exit 1
  fi
  # The check can fail: on a CPU with AVX, the in-tree native build of the same
  # solver (NMPC_NATIVE_ARCH) holds such instructions and is caught.
  if grep -q '^NMPC_NATIVE_ARCH:BOOL=ON' "$build/CMakeCache.txt" && grep -qw avx /proc/cpuinfo; then
    native=$(find "$build/config" -maxdepth 1 -name 'libh_nmpc_solver.a')
    [ -n "$native" ] && [ -n "$(beyond_baseline "$native")" ] ||
      { echo "the baseline check finds nothing in the native in-tree solver: it cannot fail"; exit 1; }
  fi
  echo "installed libraries: x86-64 baseline only ($(echo $installed | wc -w) archives)"
fi
