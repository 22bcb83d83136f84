#!/usr/bin/env bash
# Quick start, command 1: build the example trainer and run it. An MLP with LayerNorm learns
# f(x, y) = sin(3x) cos(2y) + xy/2; it prints progress, the held-out loss curve and the result,
# and writes out/fit_function/loss.{csv,svg}. Extra arguments go to the trainer (--help lists them).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/packages.sh
ensure_packages cmake make g++ libeigen3-dev
cmake --preset quickstart >/dev/null
cmake --build build/quickstart --target fit_function -j"$(nproc)"
exec build/quickstart/examples/fit_function "$@"
