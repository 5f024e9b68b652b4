#!/usr/bin/env bash
# Installs every Debian 12 package the project needs (idempotent; run as root).
#   build:     cmake, ninja, g++, pkg-config
#   runtime:   Eigen 3.4, SUNDIALS 6.4 (CVODE plant), Ipopt (reference solver)
#   generator: GiNaC (symbolic differentiation), yaml-cpp (config), CLI11 (command lines)
#   tests:     GoogleTest, Google Benchmark
#   reports:   python3-matplotlib (plots of the scenario runner)
set -euo pipefail
PACKAGES=(
  build-essential cmake ninja-build pkg-config git
  libeigen3-dev libsundials-dev coinor-libipopt-dev
  libginac-dev libyaml-cpp-dev libcli11-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  python3 python3-matplotlib python3-numpy
)
if [ "${1:-}" = "--list" ]; then printf '%s\n' "${PACKAGES[@]}"; exit 0; fi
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
