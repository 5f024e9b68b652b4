#!/usr/bin/env bash
# Installs every Debian 12 package the project needs (idempotent; run as root).
#   build:     cmake, ninja, g++, pkg-config
#   runtime:   Eigen 3.4, SUNDIALS 6.4 (CVODE plant), Ipopt (reference solver)
#   generator: GiNaC (symbolic differentiation), yaml-cpp (config), CLI11 (command lines)
#   tests:     GoogleTest, Google Benchmark; slurm-wlm and munge (the Monte Carlo
#              campaign's test starts a single-node Slurm on localhost)
#   reports:   python3-matplotlib (plots of the scenario runner)
# With --firmware, also what the aarch64 Linux firmware build needs
# (cmake --workflow --preset aarch64) and the bare-metal Cortex-M7 images
# (cmake --workflow --preset cortex-m7):
#   firmware:  the aarch64-linux-gnu cross compiler, qemu-aarch64 (runs its tests),
#              valgrind (callgrind instruction counts of scripts/firmware-report.sh),
#              arm-none-eabi-gcc with newlib and its libstdc++, qemu-system-arm
#              (runs the images on its mps2-an500 board)
# With --fuzz, also what the sanitized and fuzz builds need (cmake --workflow --preset asan, fuzz):
#   fuzz:      clang and its compiler-rt (libFuzzer, the sanitizers' runtimes and
#              FuzzedDataProvider.h; a Recommends of clang, so named here, as
#              packages are installed without their Recommends)
# --list prints the packages instead of installing them (--list --firmware: both sets).
set -euo pipefail
PACKAGES=(
  build-essential cmake ninja-build pkg-config git
  libeigen3-dev libsundials-dev coinor-libipopt-dev
  libginac-dev libyaml-cpp-dev libcli11-dev
  libgtest-dev libgmock-dev libbenchmark-dev slurm-wlm munge
  python3 python3-matplotlib python3-numpy
)
FIRMWARE_PACKAGES=(crossbuild-essential-arm64 qemu-user valgrind
  gcc-arm-none-eabi libnewlib-arm-none-eabi libstdc++-arm-none-eabi-newlib qemu-system-arm)
FUZZ_PACKAGES=(clang libclang-rt-14-dev)
list=0
for arg in "$@"; do
  case "$arg" in
    --list) list=1 ;;
    --firmware) PACKAGES+=("${FIRMWARE_PACKAGES[@]}") ;;
    --fuzz) PACKAGES+=("${FUZZ_PACKAGES[@]}") ;;
    *) echo "usage: $0 [--firmware] [--fuzz] [--list]" >&2; exit 2 ;;
  esac
done
if [ "$list" -eq 1 ]; then printf '%s\n' "${PACKAGES[@]}"; exit 0; fi
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#PACKAGES[@]} packages already installed"
  exit 0
fi
echo "setup: installing ${missing[*]}"
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "setup: done"
