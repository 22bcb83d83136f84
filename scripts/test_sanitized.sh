#!/usr/bin/env bash
# CI: the whole test suite (library, trainer, run-state reader, config parser, Unimal loader,
# MuJoCo adapter, fault script, fuzz tests) built with AddressSanitizer and UndefinedBehaviorSanitizer
# (float-cast-overflow included) in build/sanitize (the `sanitize` preset). Any sanitizer report,
# any allocation over 256 MiB or any test failure makes it exit non-zero.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/packages.sh
ensure_packages cmake make g++ libeigen3-dev googletest libgtest-dev python3-torch libmujoco-dev
cmake --preset sanitize >/dev/null
cmake --build build/sanitize -j"$(nproc)"
# halt_on_error: the first report fails its test; abort_on_error gives a core-free abort either way.
export ASAN_OPTIONS="halt_on_error=1:detect_leaks=1:max_allocation_size_mb=256:allocator_may_return_null=0"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
ctest --preset sanitize -j"$(nproc)" --timeout 900
