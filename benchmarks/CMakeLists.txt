find_package(benchmark 1.7 REQUIRED)

foreach(name bench_ad bench_gemm bench_transformer)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE odm::odm odm_warnings benchmark::benchmark)
endforeach()
