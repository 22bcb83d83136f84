// The main() of odm's benchmark binaries: Google Benchmark's, plus which SIMD kernels were built.
#pragma once

#include <benchmark/benchmark.h>

#include "odm/kernels/simd.hpp"

int main(int argc, char** argv) {
  benchmark::AddCustomContext("odm_simd", odm::kernels::kSimdName);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
