find_package(GTest 1.12 REQUIRED)
include(GoogleTest)

# One executable per test file, so they compile in parallel and a change rebuilds one.
function(odm_test name)
  add_executable(${name} ${name}.cpp)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE ODM_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/golden")
  target_link_libraries(${name} PRIVATE odm::odm odm_warnings GTest::gtest GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

odm_test(gemm_test)
odm_test(ad_elementwise_test)
odm_test(ad_transcendental_test)
odm_test(ad_matmul_test)
odm_test(ad_reduce_test)
odm_test(ad_softmax_test)
odm_test(ad_layer_norm_test)
odm_test(ad_shape_test)
odm_test(ad_losses_test)
odm_test(ad_graph_test)
odm_test(ad_no_malloc_test)
odm_test(ad_custom_node_test)
odm_test(ad_edge_shapes_test)
odm_test(nn_test)
odm_test(optim_test)
odm_test(readme_example_test)
odm_test(io_test)
odm_test(nn_parameters_test)
odm_test(optim_torch_test)
odm_test(io_safetensors_test)
odm_test(io_checkpoint_test)
odm_test(io_safetensors_fuzz_test)

# Compile-time shape checks: each case must fail to compile with its message.
get_target_property(ODM_EIGEN_INCLUDE Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
set(ODM_COMPILE_FAIL_CASES
  "1|elementwise operands have different compile-time shapes"
  "2|odm::ad::matmul: inner dimensions differ"
  "3|a temporary Param would die before the graph that uses it"
  "4|gain and bias must have the input's columns")
foreach(entry IN LISTS ODM_COMPILE_FAIL_CASES)
  string(REPLACE "|" ";" parts "${entry}")
  list(GET parts 0 case)
  list(GET parts 1 message)
  add_test(NAME compile_fail.case${case}
    COMMAND ${CMAKE_CXX_COMPILER} -std=c++20 -fsyntax-only -DODM_CASE=${case}
      -I${PROJECT_SOURCE_DIR}/include -isystem ${ODM_EIGEN_INCLUDE}
      ${CMAKE_CURRENT_SOURCE_DIR}/compile_fail/static_shapes.cpp)
  set_tests_properties(compile_fail.case${case} PROPERTIES PASS_REGULAR_EXPRESSION "${message}")
endforeach()
add_test(NAME compile_fail.control
  COMMAND ${CMAKE_CXX_COMPILER} -std=c++20 -fsyntax-only -DODM_CASE=0
    -I${PROJECT_SOURCE_DIR}/include -isystem ${ODM_EIGEN_INCLUDE}
    ${CMAKE_CURRENT_SOURCE_DIR}/compile_fail/static_shapes.cpp)

# A host project builds against odm through find_package and through add_subdirectory.
add_test(NAME consumer.find_package_and_add_subdirectory
  COMMAND ${CMAKE_COMMAND} -DODM_SOURCE_DIR=${PROJECT_SOURCE_DIR} -DODM_BINARY_DIR=${PROJECT_BINARY_DIR}
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.cmake)
set_tests_properties(consumer.find_package_and_add_subdirectory PROPERTIES TIMEOUT 300)

# The golden files are PyTorch's numbers: regenerate them and compare (skipped without torch).
add_test(NAME golden.pytorch_reference_is_current
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/torch/check_golden.sh)
set_tests_properties(golden.pytorch_reference_is_current PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)

# Checkpoints open in PyTorch and PyTorch's files open in odm (skipped without torch).
add_executable(safetensors_interop safetensors_interop.cpp)
target_link_libraries(safetensors_interop PRIVATE odm::odm odm_warnings)
add_test(NAME torch.safetensors_interop
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/torch/check_safetensors_interop.sh $<TARGET_FILE:safetensors_interop>)
set_tests_properties(torch.safetensors_interop PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)

# The example trainer: a short run must reach a result; bad flags must be refused by name.
if(TARGET fit_function)
  add_test(NAME example.fit_function_trains
    COMMAND fit_function --steps 400 --out ${CMAKE_CURRENT_BINARY_DIR}/fit_function_out)
  set_tests_properties(example.fit_function_trains PROPERTIES
    PASS_REGULAR_EXPRESSION "result: held-out MSE [0-9.]+ = [0-9]\\.[0-9]+% of the variance")
  add_test(NAME example.fit_function_rejects_bad_flags COMMAND fit_function --steps lots)
  set_tests_properties(example.fit_function_rejects_bad_flags PROPERTIES
    PASS_REGULAR_EXPRESSION "--steps: 'lots' is not an integer")
endif()

# The environment library (odm::env): contract, pure C++ body, wrappers, vector environment.
find_package(Threads REQUIRED)
foreach(name env_morphology_test env_planar_reacher_test env_vector_test env_normalize_test)
  odm_test(${name})
  target_link_libraries(${name} PRIVATE Threads::Threads)
endforeach()

# A type that misses part of the Environment concept is told which part.
set(ODM_ENV_COMPILE_FAIL_CASES
  "1|odm::env::Environment: needs `const Step& step\\(std::span<const double> action\\)`"
  "2|odm::env::Environment: needs `const Morphology& morphology\\(\\) const`"
  "3|odm::env::Environment: needs `const Step& step\\(std::span<const double> action\\)`"
  "4|e\\.step\\(action\\)[^ ]* is invalid")
foreach(entry IN LISTS ODM_ENV_COMPILE_FAIL_CASES)
  string(REPLACE "|" ";" parts "${entry}")
  list(GET parts 0 case)
  list(GET parts 1 message)
  add_test(NAME compile_fail.environment_case${case}
    COMMAND ${CMAKE_CXX_COMPILER} -std=c++20 -fsyntax-only -DODM_CASE=${case}
      -I${PROJECT_SOURCE_DIR}/include -isystem ${ODM_EIGEN_INCLUDE}
      ${CMAKE_CURRENT_SOURCE_DIR}/compile_fail/environment_concept.cpp)
  set_tests_properties(compile_fail.environment_case${case} PROPERTIES
    PASS_REGULAR_EXPRESSION "${message}")
endforeach()
add_test(NAME compile_fail.environment_control
  COMMAND ${CMAKE_CXX_COMPILER} -std=c++20 -fsyntax-only -DODM_CASE=0
    -I${PROJECT_SOURCE_DIR}/include -isystem ${ODM_EIGEN_INCLUDE}
    ${CMAKE_CURRENT_SOURCE_DIR}/compile_fail/environment_concept.cpp)

# Reinforcement learning (odm::rl): GAE and rollouts, policies, the PPO loss and trainer.
odm_test(rl_gae_test)
odm_test(rl_policy_test)
odm_test(rl_ppo_loss_test)
odm_test(rl_ppo_test)
target_link_libraries(rl_ppo_test PRIVATE Threads::Threads)
odm_test(rl_learning_test)
target_link_libraries(rl_learning_test PRIVATE Threads::Threads)
