#!/usr/bin/env bash
# Quick start, command 2: build the tests and examples and run the tests.
# python3-torch lets the golden-file test regenerate PyTorch's reference values and compare.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/packages.sh
ensure_packages cmake make g++ libeigen3-dev googletest libgtest-dev libbenchmark-dev python3-torch libmujoco-dev libhdf5-dev python3-h5py libosmesa6-dev ffmpeg libopenmpi-dev openmpi-bin
cmake --preset release >/dev/null
# Every target of the tests and examples, not the benchmarks, which no test runs (2.4 of CI's 30
# minutes on 2 cores, docs/design/0059): benchmarks/run_compare.sh builds the ones it compares,
# and `cmake --build build/release` builds them all. One aggregate target: make builds the
# targets named on its command line one after another, each on too few files for both cores.
cmake --build build/release -j"$(nproc)" --target odm_test_programs
ctest --preset release -j"$(nproc)"
