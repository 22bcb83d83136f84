#!/usr/bin/env bash
# CI: the safetensors fuzz test under AddressSanitizer and UndefinedBehaviorSanitizer.
# Builds only that target in build/sanitize (the `sanitize` preset) and runs it; any sanitizer
# report, any allocation over 256 MiB, or any test failure makes it exit non-zero.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake --preset sanitize >/dev/null
cmake --build build/sanitize --target io_safetensors_fuzz_test -j"$(nproc)"
export ASAN_OPTIONS="halt_on_error=1:detect_leaks=1:max_allocation_size_mb=256:allocator_may_return_null=0"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
exec build/sanitize/tests/io_safetensors_fuzz_test --gtest_brief=1
