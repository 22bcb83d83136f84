#!/usr/bin/env bash
# Builds the benchmarks (release preset) and compares odm with PyTorch on this machine, in one
# run. Needs Debian's python3-torch and OpenBLAS selected as libblas.so.3 (libopenblas0-pthread).
#   bash benchmarks/run_compare.sh [--update-doc docs/benchmarks.md]                kernels, 1 thread
#   bash benchmarks/run_compare.sh --transformer [--update-doc docs/benchmarks.md]  block, 1 and 2 threads
#   bash benchmarks/run_compare.sh --model [--update-doc docs/benchmarks.md]        ODM model, issue 13
#   bash benchmarks/run_compare.sh --metamorph [--update-doc docs/benchmarks.md]    MetaMorph's PPO work, issue 17
#   bash benchmarks/run_compare.sh --dt [--update-doc docs/baselines.md]            DT train step, issue 17
#   bash benchmarks/run_compare.sh --finetune [--update-doc docs/finetuning.md]     ODM finetuning's model work, issue 16
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/packages.sh
# OpenBLAS as libblas.so.3: without it PyTorch runs on the reference BLAS, which the scripts refuse.
ensure_packages cmake make g++ libeigen3-dev libbenchmark-dev python3-torch libopenblas0-pthread
cmake --preset release -DODM_BUILD_BENCHMARKS=ON >/dev/null
targets="bench_ad bench_gemm bench_transformer"
[[ "${1:-}" == "--model" ]] && targets=bench_model
[[ "${1:-}" == "--metamorph" ]] && targets=bench_metamorph
[[ "${1:-}" == "--dt" ]] && targets=bench_dt
[[ "${1:-}" == "--finetune" ]] && targets=bench_finetune
# shellcheck disable=SC2086
cmake --build build/release --target $targets -j"$(nproc)"
# The environment pins OpenBLAS to its AVX2 kernels (OPENBLAS_CORETYPE); unpinned here only, so
# PyTorch gets its best BLAS. One BLAS thread, as odm uses one. glibc's mmap and trim thresholds
# are raised so PyTorch's freed tensors are reused instead of returned to the kernel: with the
# defaults every step pays for fresh pages (9-13 us per 4 KiB here) and PyTorch runs up to 2x
# slower. odm allocates nothing per step, so the setting only helps the peer.
if [[ "${1:-}" == "--model" ]]; then
  shift
  exec env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE \
    MALLOC_MMAP_THRESHOLD_=1073741824 MALLOC_TRIM_THRESHOLD_=1073741824 \
    /usr/bin/python3 benchmarks/compare_model.py build/release/benchmarks/bench_model "$@"
fi
if [[ "${1:-}" == "--metamorph" ]]; then
  shift  # thread counts are set per run by the script itself
  exec env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE \
    MALLOC_MMAP_THRESHOLD_=1073741824 MALLOC_TRIM_THRESHOLD_=1073741824 \
    /usr/bin/python3 benchmarks/compare_metamorph.py build/release/benchmarks/bench_metamorph "$@"
fi
if [[ "${1:-}" == "--dt" ]]; then
  shift
  exec env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE \
    MALLOC_MMAP_THRESHOLD_=1073741824 MALLOC_TRIM_THRESHOLD_=1073741824 \
    /usr/bin/python3 benchmarks/compare_dt.py build/release/benchmarks/bench_dt "$@"
fi
if [[ "${1:-}" == "--finetune" ]]; then
  shift  # thread counts are set per run by the script itself
  exec env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE \
    MALLOC_MMAP_THRESHOLD_=1073741824 MALLOC_TRIM_THRESHOLD_=1073741824 \
    /usr/bin/python3 benchmarks/compare_finetune.py build/release/benchmarks/bench_finetune "$@"
fi
if [[ "${1:-}" == "--transformer" ]]; then
  shift  # thread counts are set per run by the script itself
  exec env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE \
    MALLOC_MMAP_THRESHOLD_=1073741824 MALLOC_TRIM_THRESHOLD_=1073741824 \
    /usr/bin/python3 benchmarks/compare_transformer.py build/release/benchmarks/bench_transformer "$@"
fi
exec env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 \
  MALLOC_MMAP_THRESHOLD_=1073741824 MALLOC_TRIM_THRESHOLD_=1073741824 \
  /usr/bin/python3 benchmarks/compare_torch.py build/release/benchmarks/bench_ad "$@"
