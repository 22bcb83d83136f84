#!/usr/bin/env bash
# Quick start, command 2: build everything (library tests, examples, benchmarks) and run the tests.
# python3-torch lets the golden-file test regenerate PyTorch's reference values and compare.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/packages.sh
ensure_packages cmake make g++ libeigen3-dev googletest libgtest-dev libbenchmark-dev python3-torch libmujoco-dev libhdf5-dev python3-h5py libosmesa6-dev ffmpeg libopenmpi-dev openmpi-bin
cmake --preset release >/dev/null
cmake --build build/release -j"$(nproc)"
ctest --preset release -j"$(nproc)"
