#!/usr/bin/env bash
# CI: under AddressSanitizer and UndefinedBehaviorSanitizer (float-cast-overflow included; UBSan's
# null, alignment and object-size checks left to ASan), in build/sanitize (the `sanitize` preset),
# every test of code that reads what a user or a disk
# hands a run: the trainer and its scripts (signals, resume, the fault script), the run machinery
# and run state, the settings parser, checkpoints and safetensors, the environments and their
# snapshots, the MuJoCo adapter and the Unimal loader, PPO and its windows, the thread pool, the
# dataset files (D4RL and Minari through HDF5), and every fuzz test (environments and PPO through their snapshot, trainer and window suites). Any
# sanitizer report, any allocation over 256 MiB or any failure exits non-zero.
#
#   bash scripts/test_sanitized.sh          that set (CI)
#   bash scripts/test_sanitized.sh --all    every test: also the numeric ad/nn/optim/gae/model
#                                           suites, the environments' own suites, the gym
#                                           constants and the PyTorch golden tests (about 30
#                                           CPU-minutes to build here: with the release half,
#                                           more than CI's 30 minutes; docs/design/0047)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/packages.sh
ensure_packages cmake make g++ libeigen3-dev googletest libgtest-dev python3-torch libmujoco-dev libhdf5-dev python3-h5py
cmake --preset sanitize >/dev/null
export ASAN_OPTIONS="halt_on_error=1:detect_leaks=1:max_allocation_size_mb=256:allocator_may_return_null=0"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
if [ "${1:-}" = "--all" ]; then
  cmake --build build/sanitize -j"$(nproc)"
  exec ctest --preset sanitize -j"$(nproc)" --timeout 900
fi
# The test executables are groups of test files (tests/CMakeLists.txt, docs/design/0059); the
# target odm_input_facing_tests builds the trainer and the groups that hold exactly the
# input-facing files (MuJoCo's, HDF5's and OSMesa's where they were found), in parallel.
cmake --build build/sanitize -j"$(nproc)" --target odm_input_facing_tests
# Tests of targets not built here are not discovered; the script tests that need other programs
# (PyTorch golden files, the package consumer, compile-fail cases, the library examples
# fit_function, ppo_reacher and own_environment, the data script) and the placeholders
# gtest_discover_tests leaves for executables not built (*_NOT_BUILT) are left out. So are the MPI
# tests (dist.*): LeakSanitizer reports Open MPI's own allocations (tried: 121 KB in 3,351
# allocations from its dlopened components, past MPI_Finalize), which no odm frame owns.
exec ctest --preset sanitize -j"$(nproc)" --timeout 900 \
  -E '^(compile_fail|consumer|golden|torch|data|dist)\.|^example\.(fit_function|ppo_reacher|own_environment)|_NOT_BUILT$'
