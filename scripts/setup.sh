#!/usr/bin/env bash
# Installs densus' dependencies from Debian packages, then configures and builds.
# Usage: scripts/setup.sh [--no-build]   (BUILD_DIR, BUILD_TYPE may be set in the environment)
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(build-essential cmake pkg-config libeigen3-dev libhdf5-dev hdf5-tools libgtest-dev
          libtomlplusplus-dev libcli11-dev nlohmann-json3-dev libomp-dev
          python3-h5py python3-numpy python3-scipy python3-matplotlib)
missing=()
for p in "${packages[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

[ "${1:-}" = "--no-build" ] && exit 0

BUILD_DIR=${BUILD_DIR:-build}
BUILD_TYPE=${BUILD_TYPE:-Release}
cuda_flag=()
# The CUDA backend is built whenever nvcc is present (it is never installed here).
if [ -z "${DENSUS_CUDA:-}" ] && { command -v nvcc >/dev/null 2>&1 || [ -x /usr/local/cuda/bin/nvcc ]; }; then
  DENSUS_CUDA=ON
fi
if [ "${DENSUS_CUDA:-OFF}" = "ON" ]; then
  export PATH=/usr/local/cuda/bin:$PATH
  cuda_flag=(-DDENSUS_CUDA=ON)
fi
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE="$BUILD_TYPE" "${cuda_flag[@]}"
cmake --build "$BUILD_DIR" -j "$(nproc)"
