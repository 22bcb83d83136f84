find_package(benchmark 1.7 REQUIRED)

foreach(name bench_ad bench_gemm)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE odm::odm odm_warnings benchmark::benchmark)
endforeach()

# The vector environment on a thread pool (issue 4, item 7).
find_package(Threads REQUIRED)
add_executable(bench_env bench_env.cpp)
target_link_libraries(bench_env PRIVATE odm::odm odm_warnings benchmark::benchmark Threads::Threads)
