find_package(benchmark 1.7 REQUIRED)

foreach(name bench_ad bench_gemm bench_transformer bench_data)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE odm::odm odm_warnings benchmark::benchmark)
endforeach()

# The ODM model: a pretraining step and acting (issue 13, item 8); it reuses the tests' bodies.
add_executable(bench_model bench_model.cpp)
target_link_libraries(bench_model PRIVATE odm::odm odm_warnings benchmark::benchmark)
target_include_directories(bench_model PRIVATE ${PROJECT_SOURCE_DIR}/tests)

# MetaMorph's model work in a PPO iteration, timed for benchmarks/compare_metamorph.py.
add_executable(bench_metamorph bench_metamorph.cpp)
target_link_libraries(bench_metamorph PRIVATE odm::odm odm_warnings)
# ODM finetuning's model work (acting, an update step), timed for benchmarks/compare_finetune.py.
add_executable(bench_finetune bench_finetune.cpp)
target_link_libraries(bench_finetune PRIVATE odm::odm odm_warnings)
target_include_directories(bench_finetune PRIVATE ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/examples)
# A Decision Transformer train step (issue 17, item 6); the tests' hopper-sized body.
add_executable(bench_dt bench_dt.cpp)
target_link_libraries(bench_dt PRIVATE odm::odm odm_warnings benchmark::benchmark)
target_include_directories(bench_dt PRIVATE ${PROJECT_SOURCE_DIR}/tests)

# The vector environment on a thread pool (issue 4, item 7).
find_package(Threads REQUIRED)
add_executable(bench_env bench_env.cpp)
target_link_libraries(bench_env PRIVATE odm::odm odm_warnings benchmark::benchmark Threads::Threads)

# The MuJoCo adapter against raw mj_step, and its vector environment (issue 4, item 7).
if(TARGET odm_mujoco)
  add_executable(bench_mujoco bench_mujoco.cpp)
  target_link_libraries(bench_mujoco PRIVATE odm_mujoco odm_warnings benchmark::benchmark Threads::Threads)
  target_compile_definitions(bench_mujoco PRIVATE ODM_DATA_DIR="${ODM_DATA_DIR}")
  # Unimal on flat ground, variable terrain and obstacles with the height patch (issue 18).
  add_executable(bench_worlds bench_worlds.cpp)
  target_link_libraries(bench_worlds PRIVATE odm_mujoco odm_warnings benchmark::benchmark Threads::Threads)
  target_compile_definitions(bench_worlds PRIVATE ODM_DATA_DIR="${ODM_DATA_DIR}")
endif()

# Where a pretraining step's time goes, by statement (ad::Graph::enable_profile).
add_executable(profile_model profile_model.cpp)
target_link_libraries(profile_model PRIVATE odm::odm odm_warnings)
target_include_directories(profile_model PRIVATE ${PROJECT_SOURCE_DIR}/tests)
