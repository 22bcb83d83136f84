find_package(GTest 1.12 REQUIRED)
include(GoogleTest)

# Test files share executables by area (docs/design/0059): a group's files compile a few at a time
# as one unit (CMake's unity build), so the templates they all instantiate (graphs, layers, PPO)
# are compiled once per unit instead of once per file: about half the CPU of one executable per
# file, which CI's 30 minutes on 2 cores need. -DODM_UNITY_TESTS=OFF compiles every file alone
# (same executables, same tests). A file that includes support/allocation_counter.hpp brings the
# counter's replacement operator new into its group's executable.
option(ODM_UNITY_TESTS "compile each test group's files a few at a time as one unit" ON)
set_source_files_properties(support/allocation_counter.cpp PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)
function(odm_test_group name)
  cmake_parse_arguments(G "" "BATCH" "FILES;LIBS;DEFINES" ${ARGN})
  if(NOT G_BATCH)
    set(G_BATCH 4)
  endif()
  set(sources)
  set(counts OFF)
  foreach(f IN LISTS G_FILES)
    if(NOT EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${f}.cpp)
      continue()
    endif()
    list(APPEND sources ${f}.cpp)
    file(STRINGS ${CMAKE_CURRENT_SOURCE_DIR}/${f}.cpp hit REGEX "support/allocation_counter[.]hpp")
    if(hit)
      set(counts ON)
    endif()
  endforeach()
  if(NOT sources)
    return()
  endif()
  add_executable(${name} ${sources})
  if(counts)
    target_sources(${name} PRIVATE support/allocation_counter.cpp)
  endif()
  set_target_properties(${name} PROPERTIES UNITY_BUILD ${ODM_UNITY_TESTS} UNITY_BUILD_BATCH_SIZE ${G_BATCH})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE ODM_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/golden" ${G_DEFINES})
  if(ODM_SANITIZED)  # the sanitize preset: a few slow suites take a seeded subset (docs/design/0047)
    target_compile_definitions(${name} PRIVATE ODM_SANITIZED=1)
  endif()
  target_link_libraries(${name} PRIVATE odm::odm odm_warnings GTest::gtest GTest::gtest_main ${G_LIBS})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()
# One file alone in its executable.
function(odm_test name)
  odm_test_group(${name} FILES ${name} ${ARGN})
endfunction()

find_package(Threads REQUIRED)
odm_test_group(ad_tests FILES gemm_test ad_elementwise_test ad_transcendental_test ad_matmul_test ad_reduce_test
  ad_softmax_test ad_layer_norm_test ad_shape_test ad_losses_test ad_graph_test ad_custom_node_test
  ad_edge_shapes_test)
# Alone: it configures Eigen (EIGEN_RUNTIME_NO_MALLOC, its own eigen_assert) before including it,
# which other files of one executable must not see (their inline Eigen code would differ).
odm_test(ad_no_malloc_test)
odm_test_group(nn_tests FILES nn_test nn_attention_test nn_dropout_test nn_parameters_test optim_test
  readme_example_test)
odm_test(optim_torch_test)  # alone: EIGEN_RUNTIME_NO_MALLOC, as ad_no_malloc_test
# What the sanitizer half of CI runs (scripts/test_sanitized.sh): files, checkpoints, run state.
odm_test_group(io_tests FILES io_test io_safetensors_test io_checkpoint_test io_safetensors_fuzz_test
  io_state_stream_test)
odm_test_group(run_tests FILES run_test run_inputs_fuzz_test core_thread_pool_test LIBS Threads::Threads)

# Compile-time shape checks: each case must fail to compile with its message.
get_target_property(ODM_EIGEN_INCLUDE Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
# odm_compile_fail(<prefix> <source> "<case>|<message regex>" ...): test compile_fail.<prefix>case<N>
# compiles <source> with -DODM_CASE=N and must fail with that message; <prefix>control (case 0)
# must compile.
function(odm_compile_fail prefix source)
  set(compile ${CMAKE_CXX_COMPILER} -std=c++20 -fsyntax-only -I${PROJECT_SOURCE_DIR}/include
      -isystem ${ODM_EIGEN_INCLUDE})
  foreach(entry IN LISTS ARGN)
    string(REPLACE "|" ";" parts "${entry}")
    list(GET parts 0 case)
    list(GET parts 1 message)
    add_test(NAME compile_fail.${prefix}case${case}
      COMMAND ${compile} -DODM_CASE=${case} ${CMAKE_CURRENT_SOURCE_DIR}/compile_fail/${source})
    set_tests_properties(compile_fail.${prefix}case${case} PROPERTIES
      PASS_REGULAR_EXPRESSION "${message}")
  endforeach()
  add_test(NAME compile_fail.${prefix}control
    COMMAND ${compile} -DODM_CASE=0 ${CMAKE_CURRENT_SOURCE_DIR}/compile_fail/${source})
endfunction()

odm_compile_fail("" static_shapes.cpp
  "1|elementwise operands have different compile-time shapes"
  "2|odm::ad::matmul: inner dimensions differ"
  "3|a temporary Param would die before the graph that uses it"
  "4|gain and bias must have the input's columns")

# A host project builds against odm through find_package and through add_subdirectory.
add_test(NAME consumer.find_package_and_add_subdirectory
  COMMAND ${CMAKE_COMMAND} -DODM_SOURCE_DIR=${PROJECT_SOURCE_DIR} -DODM_BINARY_DIR=${PROJECT_BINARY_DIR}
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer -DODM_EXPECT_HDF5=${ODM_HAS_HDF5} -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.cmake)
# It also installs the MuJoCo component, the bodies and the trainer, moves the prefix and runs
# the trainer from another folder (nothing compiled in points into the build tree).
set_tests_properties(consumer.find_package_and_add_subdirectory PROPERTIES TIMEOUT 600
  PASS_REGULAR_EXPRESSION "installed, moved and run from elsewhere: ok|no installed trainer to run")

# scripts/fetch_unimal.sh: the Unimal-100 bodies into data/unimal-100, each file checked.
add_test(NAME data.fetch_unimal
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/data/fetch_unimal_test.sh ${PROJECT_SOURCE_DIR}
    ${CMAKE_CURRENT_BINARY_DIR}/fetch_unimal_out)
set_tests_properties(data.fetch_unimal PROPERTIES PASS_REGULAR_EXPRESSION "fetch_unimal: ok"
  SKIP_RETURN_CODE 77 TIMEOUT 120)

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

# Attention, a transformer block and a stack against the same modules in PyTorch (float64):
# weights go through an odm checkpoint, outputs and every gradient must match to 1e-9.
add_executable(transformer_golden_dump transformer_golden_dump.cpp)
target_include_directories(transformer_golden_dump PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(transformer_golden_dump PRIVATE odm::odm odm_warnings)
add_test(NAME torch.transformer_golden
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/torch/check_transformer_golden.sh $<TARGET_FILE:transformer_golden_dump>)
set_tests_properties(torch.transformer_golden PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)

# The environment library (odm::env): contract, pure C++ body, wrappers, vector environment.
odm_test_group(env_tests FILES env_morphology_test env_planar_reacher_test env_vector_test env_normalize_test
  LIBS Threads::Threads)

# A type that misses part of the Environment concept is told which part.
odm_compile_fail(environment_ environment_concept.cpp
  "1|odm::env::Environment: needs `const Step& step\\(std::span<const double> action\\)`"
  "2|odm::env::Environment: needs `const Morphology& morphology\\(\\) const`"
  "3|odm::env::Environment: needs `const Step& step\\(std::span<const double> action\\)`"
  "4|e\\.step\\(action\\)[^ ]* is invalid")

# The MuJoCo adapter (examples/mujoco), when libmujoco-dev was found.
if(TARGET odm_mujoco)
  odm_test_group(mujoco_tests FILES mujoco_bodies_test mujoco_worlds_test mujoco_gym_constants_test
    mujoco_ragdoll_test mujoco_generator_test
    LIBS odm_mujoco Threads::Threads DEFINES ODM_DATA_DIR="${ODM_DATA_DIR}")
  # The sanitized ones: the adapter, the Unimal loader, snapshots, hostile MJCF.
  odm_test_group(mujoco_input_tests FILES mujoco_env_test mujoco_unimal_test mujoco_snapshot_test
    mujoco_mjcf_fuzz_test LIBS odm_mujoco Threads::Threads DEFINES ODM_DATA_DIR="${ODM_DATA_DIR}")
  # odm render's parts (docs/design/0065): skips (77) where no OpenGL context can be made.
  if(TARGET odm_render)
    add_executable(mujoco_render_test mujoco_render_test.cpp)
    target_link_libraries(mujoco_render_test PRIVATE odm_render odm_warnings Threads::Threads)
    add_test(NAME mujoco.render_hopper_frame COMMAND mujoco_render_test)
    set_tests_properties(mujoco.render_hopper_frame PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)
  endif()
  # The smoke example: prints the hopper's per-joint table and steps it.
  add_test(NAME example.env_info_hopper COMMAND env_info --body hopper --steps 500)
  set_tests_properties(example.env_info_hopper PROPERTIES
    PASS_REGULAR_EXPRESSION "body hopper: K=3 joints, n=2 obs and m=1 actions per joint, x=5 extero, n_s=11, n_a=3.*random actions: 500 steps")
  set(ODM_SMOKE_UNIMAL "${ODM_DATA_DIR}/unimal-100/xml/floor-1409-0-12-01-12-30-07.xml")
  if(EXISTS "${ODM_SMOKE_UNIMAL}")
    add_test(NAME example.env_info_unimal COMMAND env_info --unimal ${ODM_SMOKE_UNIMAL} --steps 300)
    set_tests_properties(example.env_info_unimal PROPERTIES
      PASS_REGULAR_EXPRESSION "K=12 joints, n=52 obs and m=2 actions per joint, x=1410 extero, n_s=1801, n_a=11")
  endif()
  add_test(NAME example.env_info_rejects_unknown_body COMMAND env_info --body hoper)
  set_tests_properties(example.env_info_rejects_unknown_body PROPERTIES
    PASS_REGULAR_EXPRESSION "unknown task 'hoper'")
endif()

# Reinforcement learning (odm::rl): GAE and rollouts, policies, the PPO loss and trainer.
odm_test_group(rl_tests FILES rl_gae_test rl_policy_test rl_ppo_loss_test rl_learning_test rl_metamorph_test
  LIBS Threads::Threads)
# The sanitized ones: PPO and its windows, environment snapshots (exact resume).
odm_test_group(rl_input_tests FILES rl_ppo_test rl_window_test env_snapshot_test BATCH 3 LIBS Threads::Threads)
# MetaMorph against its PyTorch re-implementation (float64, strict state_dict).
add_executable(metamorph_golden_dump metamorph_golden_dump.cpp)
target_include_directories(metamorph_golden_dump PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(metamorph_golden_dump PRIVATE odm::odm odm_warnings Threads::Threads)
add_test(NAME torch.metamorph_golden
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/torch/check_metamorph_golden.sh $<TARGET_FILE:metamorph_golden_dump>)
set_tests_properties(torch.metamorph_golden PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)

# The library guide's examples (docs/guide.md), briefly: they train and report an evaluation.
if(TARGET ppo_reacher)
  add_test(NAME example.ppo_reacher COMMAND ppo_reacher 3)
  set_tests_properties(example.ppo_reacher PROPERTIES PASS_REGULAR_EXPRESSION
    "iteration   3  steps   6144  ep_rew_mean +-[0-9.]+.*after 6144 steps: return -[0-9.]+ \\+- [0-9.]+ over 48 episodes")
  add_test(NAME example.own_environment COMMAND own_environment 5)
  set_tests_properties(example.own_environment PROPERTIES PASS_REGULAR_EXPRESSION
    "iteration   5  steps  10240.*point_mass: random actions -[0-9.]+, PPO after 10240 steps -[0-9.]+")
  add_test(NAME example.ppo_reacher_rejects_bad_count COMMAND ppo_reacher ten)
  set_tests_properties(example.ppo_reacher_rejects_bad_count PROPERTIES PASS_REGULAR_EXPRESSION
    "usage: ppo_reacher \\[iterations: 1..100000")
endif()

# A Unimal body by name: looked up in $ODM_UNIMAL_DIR, data/unimal-100, ../shared/data/unimal-100
# from the folder the trainer runs in (examples/common/unimal_files.hpp); a missing name says
# where it looked and how to fetch the bodies.
if(TARGET odm_trainer AND TARGET odm_mujoco)
  add_test(NAME example.odm_unimal_name_not_found COMMAND odm_trainer train --unimal no-such-unimal)
  set_tests_properties(example.odm_unimal_name_not_found PROPERTIES PASS_REGULAR_EXPRESSION
    "--unimal: no file 'no-such-unimal' \\(a name alone is looked up in \\$ODM_UNIMAL_DIR, data/unimal-100, ../shared/data/unimal-100; bash scripts/fetch_unimal.sh")
  set(name floor-1409-0-12-01-12-30-07)
  if(EXISTS "${PROJECT_SOURCE_DIR}/data/unimal-100/xml/${name}.xml" OR
     EXISTS "${PROJECT_SOURCE_DIR}/../shared/data/unimal-100/xml/${name}.xml")
    add_test(NAME example.odm_unimal_by_name COMMAND odm_trainer train --unimal ${name}
      --steps 2048 --envs 1 --out ${CMAKE_CURRENT_BINARY_DIR}/odm_unimal_name_out --overwrite)
    set_tests_properties(example.odm_unimal_by_name PROPERTIES
      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} ENVIRONMENT "ODM_UNIMAL_DIR="
      PASS_REGULAR_EXPRESSION "body unimal:[^ ]*unimal-100/xml/floor-1409-0-12-01-12-30-07.xml")
    # Its worlds (docs/design/0054): a short run on variable terrain; a setting out of range and a
    # task for a body without worlds are refused by name.
    add_test(NAME example.odm_unimal_vt COMMAND odm_trainer train --unimal ${name} --task vt
      --steps 2048 --envs 1 --out ${CMAKE_CURRENT_BINARY_DIR}/odm_unimal_vt_out --overwrite)
    set_tests_properties(example.odm_unimal_vt PROPERTIES
      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} ENVIRONMENT "ODM_UNIMAL_DIR="
      PASS_REGULAR_EXPRESSION "body unimal:[^ ]*floor-1409-0-12-01-12-30-07.xml\\|vt")
    add_test(NAME example.odm_unimal_task_out_of_range COMMAND odm_trainer train --unimal ${name}
      --task obstacles:count=900)
    set_tests_properties(example.odm_unimal_task_out_of_range PROPERTIES
      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} ENVIRONMENT "ODM_UNIMAL_DIR="
      PASS_REGULAR_EXPRESSION "--task: odm::mujoco: world setting obstacles.count = 900 is out of range: must be in \\[0, 500\\]")
  endif()
  add_test(NAME example.odm_task_needs_unimal COMMAND odm_trainer train --body hopper --task vt)
  set_tests_properties(example.odm_task_needs_unimal PROPERTIES
    PASS_REGULAR_EXPRESSION "--task vt: tasks are for Unimal bodies \\(--unimal <file>\\); --body hopper has its own")
  # odm generate (docs/design/0073): the same seed twice gives the same files, which a short
  # training run reads as any Unimal file; bad flags and a seed out of tries are named.
  set(gen ${CMAKE_CURRENT_BINARY_DIR}/odm_generate)
  add_test(NAME example.odm_generate_same_seed_same_files COMMAND bash -c
    "set -e; rm -rf \"$1\"; \"$0\" generate --count 3 --seed 3 --out \"$1/a\"; \"$0\" generate --count 3 --seed 3 --out \"$1/b\"; \
     diff -r \"$1/a\" \"$1/b\"; test $(ls \"$1/a/xml\" | wc -l) = 3; test $(ls \"$1/a/metadata\" | wc -l) = 3; \
     \"$0\" train --unimal \"$1/a/xml/gen-3-0000.xml\" --steps 2048 --envs 1 --out \"$1/run\""
    $<TARGET_FILE:odm_trainer> ${gen})
  set_tests_properties(example.odm_generate_same_seed_same_files PROPERTIES
    PASS_REGULAR_EXPRESSION "body unimal:[^ ]*odm_generate/a/xml/gen-3-0000.xml")
  foreach(bad "count 0|--count: '0' is not an integer in \\[1, 100000\\]"
              "max-limbs 12|--max-limbs: '12' is not an integer in \\[1, 11\\]"
              "min-limbs 5 --max-limbs 3|--max-limbs 3 is below --min-limbs 5"
              "seed -1|--seed: '-1' is not an integer in \\[0, "
              "colour red|unknown flag --colour"
              "tries 1 --count 6 --seed 5|generator seed 5 gave no valid body [0-9]+ in 1 tries \\(the last: ")
    string(REPLACE "|" ";" parts "${bad}")
    list(GET parts 0 flags)
    list(GET parts 1 want)
    string(REPLACE " " ";" flags "--${flags}")
    string(MAKE_C_IDENTIFIER "${flags}" id)
    add_test(NAME example.odm_generate_refuses_${id} COMMAND odm_trainer generate ${flags} --out ${gen}_refused)
    set_tests_properties(example.odm_generate_refuses_${id} PROPERTIES PASS_REGULAR_EXPRESSION "${want}")
  endforeach()
  add_test(NAME example.odm_generate_keeps_other_files COMMAND bash -c
    "rm -rf \"$1\" && mkdir -p \"$1/xml\" && echo mine > \"$1/xml/gen-3-0000.xml\" && \"$0\" generate --seed 3 --out \"$1\"; grep -x mine \"$1/xml/gen-3-0000.xml\""
    $<TARGET_FILE:odm_trainer> ${gen}_kept)
  set_tests_properties(example.odm_generate_keeps_other_files PROPERTIES PASS_REGULAR_EXPRESSION
    "gen-3-0000.xml already exists with other contents; choose another --out or seed\nmine")
  add_test(NAME example.odm_generate_needs_out COMMAND odm_trainer generate --count 1)
  set_tests_properties(example.odm_generate_needs_out PROPERTIES
    PASS_REGULAR_EXPRESSION "--out: give the folder to write the bodies to")
endif()

# The example trainer (examples/trainer, program `odm`): a short run, evaluation of its checkpoint,
# the Random baseline, refusals by name, and Ctrl-C then --resume.
if(TARGET odm_trainer)
  set(ODM_TRAINER_OUT ${CMAKE_CURRENT_BINARY_DIR}/odm_trainer_out)
  add_test(NAME example.odm_train_short
    COMMAND odm_trainer train --steps 16384 --envs 2 --checkpoint-every 8192 --overwrite --out ${ODM_TRAINER_OUT})
  set_tests_properties(example.odm_train_short PROPERTIES FIXTURES_SETUP odm_trained
    PASS_REGULAR_EXPRESSION "done at step 16384: ep_rew_mean -[0-9.]+; wrote")
  add_test(NAME example.odm_eval_checkpoint
    COMMAND odm_trainer eval --checkpoint ${ODM_TRAINER_OUT}/checkpoint.safetensors --episodes 8)
  set_tests_properties(example.odm_eval_checkpoint PROPERTIES FIXTURES_REQUIRED odm_trained
    PASS_REGULAR_EXPRESSION "ppo on reacher2, 8 episodes \\(deterministic\\): return -[0-9.]+ \\+- [0-9.]+, length 50.0")
  find_package(Python3 COMPONENTS Interpreter)
  if(Python3_Interpreter_FOUND)
    add_test(NAME example.odm_checkpoint_holds_normalisers_and_optimizer
      COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/trainer/checkpoint_keys.py
        ${ODM_TRAINER_OUT}/checkpoint.safetensors)
    set_tests_properties(example.odm_checkpoint_holds_normalisers_and_optimizer PROPERTIES
      FIXTURES_REQUIRED odm_trained
      PASS_REGULAR_EXPRESSION "action_net.weight.*log_std.*optim.log_std.exp_avg_sq.*metadata:.*odm.config.*odm.obs_norm.count odm.obs_norm.mean odm.obs_norm.var.*odm.reward_norm.var.*odm.rng odm.run_state.*obs_norm.mean entries: 11")
  endif()
  add_test(NAME example.odm_eval_random COMMAND odm_trainer eval --algo random --body reacher3 --episodes 8)
  set_tests_properties(example.odm_eval_random PROPERTIES
    PASS_REGULAR_EXPRESSION "random on reacher3, 8 episodes")
  add_test(NAME example.odm_resume_other_body
    COMMAND odm_trainer train --resume ${ODM_TRAINER_OUT}/checkpoint.safetensors --body reacher3)
  set_tests_properties(example.odm_resume_other_body PROPERTIES FIXTURES_REQUIRED odm_trained
    PASS_REGULAR_EXPRESSION "is a run of body 'reacher2', not 'reacher3'")
  foreach(case
      "unknown_body|train --body walker|unknown body 'walker'"
      "unknown_preset|train --preset tuned|unknown preset 'tuned' \\(known: sb3, paper, metamorph\\)"
      "unknown_flag|train --speed 3|unknown flag --speed"
      "unknown_command|fly|unknown command 'fly'"
      "missing_checkpoint|eval --checkpoint nowhere.safetensors|no file 'nowhere.safetensors'"
      "missing_resume|train --resume nowhere.safetensors|--resume: no file 'nowhere.safetensors'"
      "unknown_flag_lists_known|train --gae-lamda 0.9|unknown flag --gae-lamda \\(see --help. known: preset, body, .*steps_per_env, .*gamma"
      "alias_and_name_twice|train --lambda 0.9 --gae_lambda 0.8|--gae_lambda and --lambda are the same setting, given twice"
      "flag_missing_value|train --seed --envs 2|--seed: needs a value \\(integer"
      "bad_switch_value|train --overwrite=maybe --list-settings|--overwrite: 'maybe' is not true or false"
      "bad_activation|train --activation sigmoid|--activation: 'sigmoid' is not an activation \\(allowed: tanh, relu\\)"
      "bad_net_arch|train --net-arch pi=64|--net-arch: 'pi=64': give both pi=... and vf=..."
      "zero_width|train --net-arch 64,0|--net-arch: '0' is not a whole number in \\[1, 65536\\]"
      "bad_log_std_init|train --log-std-init 5|--log-std-init: '5' is not a number in \\[-20, 2\\]"
      "flag_only_in_file|train --config ${CMAKE_CURRENT_SOURCE_DIR}/trainer/flag_in_file.cfg|flag_in_file.cfg:2: 'out' is a command-line flag only"
      "preset_contradicts_config|train --preset sb3 --config ${CMAKE_CURRENT_SOURCE_DIR}/trainer/paper_short.cfg|--preset sb3 contradicts 'preset = paper'"
      "eval_switch_value|eval --algo random --body reacher2 --json=perhaps|--json: 'perhaps' is not true or false")
    string(REPLACE "|" ";" parts "${case}")
    list(GET parts 0 name)
    list(GET parts 1 args)
    list(GET parts 2 message)
    separate_arguments(args)
    add_test(NAME example.odm_rejects_${name} COMMAND odm_trainer ${args})
    set_tests_properties(example.odm_rejects_${name} PROPERTIES PASS_REGULAR_EXPRESSION "${message}")
  endforeach()
  add_test(NAME example.odm_train_from_config_file
    COMMAND odm_trainer train --config ${CMAKE_CURRENT_SOURCE_DIR}/trainer/paper_short.cfg --steps 4096
      --envs 4 --overwrite --out ${CMAKE_CURRENT_BINARY_DIR}/odm_config_out)
  set_tests_properties(example.odm_train_from_config_file PROPERTIES
    PASS_REGULAR_EXPRESSION "preset 'paper \\+ [^']*paper_short.cfg'.*done at step 4096")
  add_test(NAME example.odm_rejects_unknown_setting
    COMMAND odm_trainer train --config ${CMAKE_CURRENT_SOURCE_DIR}/trainer/unknown_setting.cfg)
  set_tests_properties(example.odm_rejects_unknown_setting PROPERTIES
    PASS_REGULAR_EXPRESSION "unknown_setting.cfg:2: unknown setting 'speed' \\(known: preset, steps, envs, .*gamma, lambda")
  # The settings table (docs/design/0050): SB3's names as aliases, --flag=value, switches alone,
  # defaults that are SB3's (1 copy x 2048 steps), the source of every value, honest budgets.
  add_test(NAME example.odm_defaults_are_sb3s COMMAND odm_trainer train --list-settings)
  set_tests_properties(example.odm_defaults_are_sb3s PROPERTIES PASS_REGULAR_EXPRESSION
    "envs = 1 +# default.*steps_per_env = 2048 +# default.*minibatch = 64 +# default.*epochs = 10 +# default.*lr = 0.0003 +# default.*lambda = 0.95 +# default.*clip = 0.2 +# default.*critic_coef = 0.5 +# default.*normalize_observations = false +# default.*normalize_rewards = false +# default.*net_arch = 64,64 +# default.*activation = tanh")
  add_test(NAME example.odm_sb3_names_are_aliases
    COMMAND odm_trainer train --gae_lambda 0.9 --batch-size=32 --vf_coef 0.7 --ent-coef 0.01 --n_steps 512
      --n-epochs 4 --learning_rate=1e-4 --clip_range 0.1 --max-grad-norm 0.8 --n_envs 3 --list-settings)
  set_tests_properties(example.odm_sb3_names_are_aliases PROPERTIES PASS_REGULAR_EXPRESSION
    "envs = 3 +# flag.*steps_per_env = 512 +# flag.*minibatch = 32 +# flag.*epochs = 4 +# flag.*lr = 0.0001 +# flag.*lambda = 0.9 +# flag.*clip = 0.2?1? +# flag.*critic_coef = 0.7 +# flag.*entropy_coef = 0.01 +# flag.*max_grad_norm = 0.8 +# flag")
  add_test(NAME example.odm_config_file_and_flag_sources
    COMMAND odm_trainer train --preset paper --config ${CMAKE_CURRENT_SOURCE_DIR}/trainer/sb3_names.cfg --gamma 0.97 --list-settings)
  set_tests_properties(example.odm_config_file_and_flag_sources PROPERTIES PASS_REGULAR_EXPRESSION
    "preset = paper.*minibatch = 128 +# config [^\n]*sb3_names.cfg.*lr = 0.0005 +# preset paper.*gamma = 0.97 +# flag.*lambda = 0.8 +# config.*net_arch = pi=32,32.vf=16 +# config.*activation = relu +# config")
  add_test(NAME example.odm_budget_is_honest
    COMMAND odm_trainer train --steps=10 --envs 2 --steps-per-env 512 --overwrite --out ${CMAKE_CURRENT_BINARY_DIR}/odm_budget_out)
  set_tests_properties(example.odm_budget_is_honest PROPERTIES PASS_REGULAR_EXPRESSION
    "budget: --steps 10 -> 1024 steps: 1 iterations of 1024 \\(2 copies x 512 steps\\).*train 1024/1024 .*done at step 1024")
  add_test(NAME example.odm_help_describes_every_flag COMMAND odm_trainer train --help)
  set_tests_properties(example.odm_help_describes_every_flag PROPERTIES PASS_REGULAR_EXPRESSION
    "--preset <choice> +the defaults under.*\\(default sb3. allowed sb3, paper, metamorph\\).*--lambda <number> +GAE's lambda.*also gae_lambda.*--net-arch <widths>")
  add_test(NAME example.odm_trainer_doc_is_current
    COMMAND bash -c "diff <(\"$0\" train --help-markdown) \"$1\" && echo 'docs/trainer.md is current'"
      $<TARGET_FILE:odm_trainer> ${PROJECT_SOURCE_DIR}/docs/trainer.md)
  set_tests_properties(example.odm_trainer_doc_is_current PROPERTIES PASS_REGULAR_EXPRESSION "docs/trainer.md is current")
  # Reusing a run directory needs --resume (or --overwrite); evaluation during training; odm eval --json.
  add_test(NAME example.odm_run_directory_and_evaluation
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/trainer/run_directory_and_evaluation.sh $<TARGET_FILE:odm_trainer>
      ${CMAKE_CURRENT_BINARY_DIR}/odm_rundir_out)
  set_tests_properties(example.odm_run_directory_and_evaluation PROPERTIES
    PASS_REGULAR_EXPRESSION "run directory and evaluation: ok" TIMEOUT 120)
  # The MuJoCo bodies through the same trainer: 5 iterations lift hopper's deterministic return
  # from the Random baseline's ~16 to over 100 (224 when measured); unknown names list the known.
  if(TARGET odm_mujoco)
    set(ODM_HOPPER_OUT ${CMAKE_CURRENT_BINARY_DIR}/odm_hopper_out)
    add_test(NAME example.odm_train_hopper_short
      COMMAND odm_trainer train --body hopper --steps 20480 --envs 2 --overwrite --out ${ODM_HOPPER_OUT})
    set_tests_properties(example.odm_train_hopper_short PROPERTIES FIXTURES_SETUP odm_hopper_trained
      PASS_REGULAR_EXPRESSION "body hopper, 2 copies.*done at step 20480: ep_rew_mean [0-9.]+; wrote")
    add_test(NAME example.odm_eval_hopper
      COMMAND odm_trainer eval --checkpoint ${ODM_HOPPER_OUT}/checkpoint.safetensors --episodes 5)
    set_tests_properties(example.odm_eval_hopper PROPERTIES FIXTURES_REQUIRED odm_hopper_trained
      PASS_REGULAR_EXPRESSION "ppo on hopper, 5 episodes \\(deterministic\\): return [1-9][0-9][0-9]+\\.[0-9]+ \\+- ")
    add_test(NAME example.odm_resume_hopper
      COMMAND odm_trainer train --body hopper --resume ${ODM_HOPPER_OUT}/checkpoint.safetensors
        --steps 24576 --envs 2 --overwrite --out ${CMAKE_CURRENT_BINARY_DIR}/odm_hopper_resumed)
    set_tests_properties(example.odm_resume_hopper PROPERTIES FIXTURES_REQUIRED odm_hopper_trained
      PASS_REGULAR_EXPRESSION "resumed .*odm_hopper_out/checkpoint.safetensors at step 20480.*done at step 24576")
    # `odm train --body hopper` alone: the body file's settings are the ones in effect.
    add_test(NAME example.odm_body_file_alone
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/trainer/body_file_alone.sh $<TARGET_FILE:odm_trainer>
        ${CMAKE_CURRENT_BINARY_DIR}/odm_body_file_out)
    set_tests_properties(example.odm_body_file_alone PROPERTIES
      PASS_REGULAR_EXPRESSION "body file alone: ok" TIMEOUT 120)
    if(TARGET odm_render)  # odm render end to end: a key frame, and a short mp4 where ffmpeg is
      add_test(NAME example.odm_render_hopper_random
        COMMAND odm_trainer render --body hopper --algo random --seconds 1 --keyframes 0.5,1 --width 160
                --height 120 --no-video --out ${CMAKE_CURRENT_BINARY_DIR}/odm_render_out)
      set_tests_properties(example.odm_render_hopper_random PROPERTIES TIMEOUT 300
        PASS_REGULAR_EXPRESSION "random on hopper: 1.00 s .125 steps of 0.0080 s., 2 key frames"
        SKIP_REGULAR_EXPRESSION "no OpenGL context")
      add_test(NAME example.odm_render_hopper_video
        COMMAND odm_trainer render --body hopper --algo random --seconds 0.5 --keyframes 0.5 --width 160
                --height 120 --out ${CMAKE_CURRENT_BINARY_DIR}/odm_render_video_out)
      set_tests_properties(example.odm_render_hopper_video PROPERTIES TIMEOUT 300
        PASS_REGULAR_EXPRESSION "1 key frames and video.mp4"
        SKIP_REGULAR_EXPRESSION "no OpenGL context;ffmpeg is not on PATH")
      add_test(NAME example.odm_render_rejects_reacher
        COMMAND odm_trainer render --body reacher2 --algo random --no-video)
      set_tests_properties(example.odm_render_rejects_reacher PROPERTIES
        PASS_REGULAR_EXPRESSION "odm render draws MuJoCo bodies; 'reacher2' is not one")
    endif()
    add_test(NAME example.odm_eval_hopper_random COMMAND odm_trainer eval --algo random --body hopper --episodes 5)
    set_tests_properties(example.odm_eval_hopper_random PROPERTIES
      PASS_REGULAR_EXPRESSION "random on hopper, 5 episodes \\(uniform actions\\): return [0-9]+")
    add_test(NAME example.odm_rejects_unknown_mujoco_body COMMAND odm_trainer train --body hoper)
    set_tests_properties(example.odm_rejects_unknown_mujoco_body PROPERTIES
      PASS_REGULAR_EXPRESSION "unknown body 'hoper' \\(known: reacher2 .*, hopper, .*humanoid_standup; or --unimal <file.xml>\\)")
    add_test(NAME example.odm_rejects_missing_unimal COMMAND odm_trainer train --unimal nowhere.xml)
    set_tests_properties(example.odm_rejects_missing_unimal PROPERTIES
      PASS_REGULAR_EXPRESSION "--unimal: no file 'nowhere.xml'")
    add_test(NAME example.odm_rejects_body_and_unimal COMMAND odm_trainer train --body hopper --unimal x.xml)
    set_tests_properties(example.odm_rejects_body_and_unimal PROPERTIES
      PASS_REGULAR_EXPRESSION "give --body or --unimal, not both")
    if(EXISTS "${ODM_SMOKE_UNIMAL}")
      add_test(NAME example.odm_train_unimal_short
        COMMAND odm_trainer train --unimal ${ODM_SMOKE_UNIMAL} --steps 4096 --envs 2 --overwrite
          --out ${CMAKE_CURRENT_BINARY_DIR}/odm_unimal_out)
      set_tests_properties(example.odm_train_unimal_short PROPERTIES
        PASS_REGULAR_EXPRESSION "body unimal:.*floor-1409-0-12-01-12-30-07.xml, 2 copies.*done at step 4096")
    endif()
  endif()
  # Ctrl-C, then --resume: the same final checkpoint file and progress rows as a run left alone;
  # likewise a resume from a periodic checkpoint (docs/design/0038). And a NaN put into a
  # parameter stops the run by name, keeping the last good checkpoint. Under the sanitizers an
  # iteration takes many times longer, so these runs are shorter there and still outlast the
  # signal, which lands after the first iteration (docs/design/0047).
  if(ODM_SANITIZED)
    set(collect_long 16384 5000)        # odm collect's long pioneer (signals land after 4 rollouts of 32)
    set(interrupt_steps 40960 20480)    # reacher2 (10 iterations of 2 x 2048), then the others
    set(exact_steps 16384 8192 16384 8192)  # reacher3_passive total, resume point; ant likewise
  else()
    set(collect_long 65536 20000)
    set(interrupt_steps 163840 81920)
    set(exact_steps 40960 16384 24576 8192)
  endif()
  list(GET interrupt_steps 0 int_steps)
  list(GET interrupt_steps 1 sig_steps)
  list(GET exact_steps 0 exact_total)
  list(GET exact_steps 1 exact_from)
  list(GET exact_steps 2 ant_total)
  list(GET exact_steps 3 ant_from)
  add_test(NAME example.odm_interrupt_and_resume
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/trainer/interrupt_and_resume.sh $<TARGET_FILE:odm_trainer>
      ${CMAKE_CURRENT_BINARY_DIR}/odm_interrupt_out reacher2 ${int_steps})
  set_tests_properties(example.odm_interrupt_and_resume PROPERTIES
    PASS_REGULAR_EXPRESSION "interrupt and resume: ok" TIMEOUT 120)
  foreach(signal TERM HUP)  # a batch scheduler's stop and a closed terminal save as Ctrl-C does
    add_test(NAME example.odm_sig${signal}_and_resume
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/trainer/interrupt_and_resume.sh $<TARGET_FILE:odm_trainer>
        ${CMAKE_CURRENT_BINARY_DIR}/odm_sig${signal}_out reacher2 ${sig_steps} ${signal})
    set_tests_properties(example.odm_sig${signal}_and_resume PROPERTIES
      PASS_REGULAR_EXPRESSION "interrupt and resume: ok" TIMEOUT 120)
  endforeach()
  # Full disks, signals, two runs on one directory, hostile flags, settings and checkpoints
  # (tests/faults/faults.sh; its table is docs/reliability.md).
  add_test(NAME faults.odm_trainer
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/faults/faults.sh $<TARGET_FILE:odm_trainer>
      ${CMAKE_CURRENT_BINARY_DIR}/odm_faults_out)
  set_tests_properties(faults.odm_trainer PROPERTIES PASS_REGULAR_EXPRESSION "faults: ok" TIMEOUT 300)
  add_test(NAME example.odm_resume_is_exact
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/trainer/resume_is_exact.sh $<TARGET_FILE:odm_trainer>
      ${CMAKE_CURRENT_BINARY_DIR}/odm_resume_exact_out reacher3_passive ${exact_total} ${exact_from})
  set_tests_properties(example.odm_resume_is_exact PROPERTIES
    PASS_REGULAR_EXPRESSION "final checkpoint identical" TIMEOUT 120)
  add_test(NAME example.odm_metamorph_resume_is_exact
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/trainer/metamorph_resume_is_exact.sh $<TARGET_FILE:odm_trainer>
      ${CMAKE_CURRENT_BINARY_DIR}/odm_metamorph_resume_out)
  set_tests_properties(example.odm_metamorph_resume_is_exact PROPERTIES
    PASS_REGULAR_EXPRESSION "final checkpoint identical" TIMEOUT 120)
  add_test(NAME example.odm_nan_stops_and_keeps_last_good_checkpoint
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/trainer/nan_fault.sh $<TARGET_FILE:odm_trainer>
      ${CMAKE_CURRENT_BINARY_DIR}/odm_nan_out)
  set_tests_properties(example.odm_nan_stops_and_keeps_last_good_checkpoint PROPERTIES
    PASS_REGULAR_EXPRESSION "nan fault: ok" TIMEOUT 120)
  if(TARGET odm_mujoco)  # contacts, RK4 and the normalisers through a MuJoCo resume
    add_test(NAME example.odm_interrupt_and_resume_hopper
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/trainer/interrupt_and_resume.sh $<TARGET_FILE:odm_trainer>
        ${CMAKE_CURRENT_BINARY_DIR}/odm_interrupt_hopper_out hopper ${sig_steps})
    set_tests_properties(example.odm_interrupt_and_resume_hopper PROPERTIES
      PASS_REGULAR_EXPRESSION "interrupt and resume: ok" TIMEOUT 180)
    add_test(NAME example.odm_resume_is_exact_ant
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/trainer/resume_is_exact.sh $<TARGET_FILE:odm_trainer>
        ${CMAKE_CURRENT_BINARY_DIR}/odm_resume_exact_ant_out ant ${ant_total} ${ant_from})
    set_tests_properties(example.odm_resume_is_exact_ant PROPERTIES
      PASS_REGULAR_EXPRESSION "final checkpoint identical" TIMEOUT 180)
  endif()
endif()

# odm collect and odm dataset (odm::hdf5): a tiny collection end to end, killed and resumed to
# byte-identical files, odm dataset info against the collection's summary, and the refusals.
if(TARGET odm_trainer AND TARGET odm_hdf5)
  add_test(NAME example.odm_collect_and_resume
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/trainer/collect_and_resume.sh $<TARGET_FILE:odm_trainer>
      ${CMAKE_CURRENT_BINARY_DIR}/odm_collect_out reacher2 ${collect_long})
  set_tests_properties(example.odm_collect_and_resume PROPERTIES
    PASS_REGULAR_EXPRESSION "collect and resume: ok" TIMEOUT 300)
  foreach(case
      "unknown_body|collect --body hoper --out ${CMAKE_CURRENT_BINARY_DIR}/odm_collect_never|--body: unknown body 'hoper' \\(known: "
      "level_steps_zero|collect --level-steps 0|--level-steps: '0' is not a whole number in \\[1, 1000000000\\]"
      "level_steps_huge|collect --level-steps 2e9|--level-steps: '2e9' is not a whole number in \\[1, 1000000000\\]"
      "snapshot_episodes|collect --snapshot-episodes 0|--snapshot-episodes: '0' is not a whole number in \\[1, 10000\\]"
      "no_snapshot_before_the_end|collect --steps 4096 --snapshot-every 5000|--snapshot-every 5000: the pioneer's first snapshot would be at step 6144, not before its last step 4096"
      "resume_nothing|collect --resume ${CMAKE_CURRENT_BINARY_DIR}/odm_collect_nowhere|--resume .*odm_collect_nowhere: no collection there \\(no collect.txt\\)"
      "resume_and_overwrite|collect --resume ${CMAKE_CURRENT_BINARY_DIR} --overwrite|--resume and --overwrite contradict"
      "collect_flag_in_train|train --level-steps 5|--level-steps is a setting of odm collect, not of this command"
      "dataset_no_file|dataset info ${CMAKE_CURRENT_BINARY_DIR}/no-such.hdf5|odm dataset: no file '.*no-such.hdf5'"
      "dataset_not_hdf5|dataset info ${PROJECT_SOURCE_DIR}/README.md|README.md: not a readable HDF5 file"
      "dataset_subcommand|dataset list|odm dataset: unknown subcommand 'list' \\(known: info\\)"
      "dataset_needs_file|dataset info|odm dataset: info: needs a FILE")
    string(REPLACE "|" ";" parts "${case}")
    list(GET parts 0 name)
    list(GET parts 1 args)
    list(GET parts 2 message)
    separate_arguments(args)
    add_test(NAME example.odm_collect_rejects_${name} COMMAND odm_trainer ${args})
    set_tests_properties(example.odm_collect_rejects_${name} PROPERTIES PASS_REGULAR_EXPRESSION "${message}")
  endforeach()
  # No settings folder (a copied binary): odm collect refuses rather than skip a body's tuned file.
  add_test(NAME example.odm_collect_rejects_no_settings_folder
    COMMAND odm_trainer collect --body reacher2 --out ${CMAKE_CURRENT_BINARY_DIR}/odm_collect_no_settings)
  set_tests_properties(example.odm_collect_rejects_no_settings_folder PROPERTIES
    ENVIRONMENT "ODM_SETTINGS_DIR=${CMAKE_CURRENT_BINARY_DIR}/no-such-settings"
    PASS_REGULAR_EXPRESSION "no settings folder found .*the pioneer for 'reacher2' would train without the body's tuned settings file")
  if(TARGET odm_mujoco)  # hopper, tiny: every level written, medium-expert = medium + expert
    add_test(NAME example.odm_collect_hopper_tiny
      COMMAND odm_trainer collect --body hopper --steps 8192 --level-steps 2000 --snapshot-every 4096
        --snapshot-episodes 2 --overwrite --out ${CMAKE_CURRENT_BINARY_DIR}/odm_collect_hopper_out)
    set_tests_properties(example.odm_collect_hopper_tiny PROPERTIES
      PASS_REGULAR_EXPRESSION "\\| medium-replay \\| 4096 \\| [0-9]+ \\|.*\\| medium-expert \\| 4000 \\|" TIMEOUT 120
      FIXTURES_SETUP odm_collect_hopper)
    # Its physics states, read with h5py: every row's observation is its state's (skips without h5py).
    add_test(NAME example.odm_collect_hopper_states
      COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/trainer/collect_states.py
        ${CMAKE_CURRENT_BINARY_DIR}/odm_collect_hopper_out)
    set_tests_properties(example.odm_collect_hopper_states PROPERTIES
      FIXTURES_REQUIRED odm_collect_hopper PASS_REGULAR_EXPRESSION "collect states: ok" SKIP_RETURN_CODE 77)
  endif()
endif()

# The ODM model (issue 13): small executables, the model's TUs compile slowly.
odm_test_group(model_tests FILES model_gradient_test model_masking_test model_bodies_test model_acting_test
  rl_odm_policy_test rl_windowed_actor_test rl_odm_multibody_test BATCH 3 LIBS Threads::Threads)
add_executable(model_golden_dump model_golden_dump.cpp)
target_include_directories(model_golden_dump PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(model_golden_dump PRIVATE odm::odm odm_warnings)
add_test(NAME torch.model_golden
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/torch/check_model_golden.sh $<TARGET_FILE:model_golden_dump>)
set_tests_properties(torch.model_golden PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)

# Offline datasets (odm::data): the sampler needs only the header-only core; the files need
# odm::hdf5. The h5py checks skip when /usr/bin/python3 cannot import h5py (python3-h5py).
odm_test(data_sampler_test)
if(TARGET odm_hdf5)
  odm_test_group(data_file_tests FILES data_hdf5_test data_hdf5_fuzz_test LIBS odm_hdf5
    DEFINES ODM_H5PY_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/data/h5py_interop.py")
endif()

# Data-parallel training over MPI (odm::mpi, issue 20): 2 ranks on this machine under mpirun.
if(TARGET odm_mpi)
  find_program(ODM_MPIRUN mpirun)
  add_executable(dist_ppo_test dist_ppo_test.cpp)
  target_link_libraries(dist_ppo_test PRIVATE odm_mpi odm_warnings)
  if(ODM_MPIRUN)
    add_test(NAME dist.ppo_two_ranks_equal_one
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/dist/mpirun.sh 2 $<TARGET_FILE:dist_ppo_test> equivalence)
    set_tests_properties(dist.ppo_two_ranks_equal_one PROPERTIES
      PASS_REGULAR_EXPRESSION "dist_ppo_test: equivalence ok" TIMEOUT 120 PROCESSORS 2)
    add_test(NAME dist.ppo_faults_end_the_job
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/dist/faults.sh $<TARGET_FILE:dist_ppo_test>)
    set_tests_properties(dist.ppo_faults_end_the_job PROPERTIES TIMEOUT 180 PROCESSORS 2)
    if(TARGET odm_trainer)
      add_test(NAME dist.odm_train_two_ranks
        COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/dist/trainer.sh $<TARGET_FILE:odm_trainer>
                ${CMAKE_CURRENT_BINARY_DIR}/dist_trainer_runs)
      set_tests_properties(dist.odm_train_two_ranks PROPERTIES
        PASS_REGULAR_EXPRESSION "dist trainer: ok" TIMEOUT 300 PROCESSORS 2)
      add_test(NAME dist.odm_metamorph_two_ranks
        COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/dist/metamorph.sh $<TARGET_FILE:odm_trainer>
                ${CMAKE_CURRENT_BINARY_DIR}/dist_metamorph_runs)
      set_tests_properties(dist.odm_metamorph_two_ranks PROPERTIES
        PASS_REGULAR_EXPRESSION "dist metamorph: ok" TIMEOUT 300 PROCESSORS 2)
    endif()
  endif()
endif()

# Pretraining (issue 15): the loss, the trainer (curriculum, freezing, resume, refusals).
odm_test_group(pretrain_tests FILES pretrain_loss_test pretrain_trainer_test LIBS Threads::Threads)
if(TARGET odm_hdf5)
  add_executable(pretrain_fixture_datasets pretrain_fixture_datasets.cpp)
  target_include_directories(pretrain_fixture_datasets PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(pretrain_fixture_datasets PRIVATE odm_hdf5 odm_warnings)
  # odm pretrain end to end on those datasets: a tiny curriculum, Ctrl-C and --resume equal to an
  # uninterrupted run, a NaN stops the run keeping the last good checkpoint, bad input refused,
  # and odm eval of the pretrained checkpoint.
  add_test(NAME trainer.pretrain_end_to_end
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/trainer/pretrain_end_to_end.sh $<TARGET_FILE:odm_trainer>
            $<TARGET_FILE:pretrain_fixture_datasets>)
  set_tests_properties(trainer.pretrain_end_to_end PROPERTIES TIMEOUT 300)
  # The same under mpirun -np 2 (issue 20): 2 ranks equal one process of 2 shards, resume, faults.
  if(TARGET odm_mpi AND TARGET odm_trainer AND ODM_MPIRUN)
    add_test(NAME dist.odm_pretrain_two_ranks
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/dist/pretrain.sh $<TARGET_FILE:odm_trainer>
              $<TARGET_FILE:pretrain_fixture_datasets> ${CMAKE_CURRENT_BINARY_DIR}/dist_pretrain_runs)
    set_tests_properties(dist.odm_pretrain_two_ranks PROPERTIES
      PASS_REGULAR_EXPRESSION "dist pretrain: ok" TIMEOUT 300 PROCESSORS 2)
    # The other trainers under mpirun -np 2 (issue 20): equal to one process of 2 shards, resume,
    # refusal of another rank count (finetune from scratch and pretrained, DT bit for bit).
    add_test(NAME dist.odm_finetune_two_ranks
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/dist/finetune.sh $<TARGET_FILE:odm_trainer>
              $<TARGET_FILE:pretrain_fixture_datasets> ${CMAKE_CURRENT_BINARY_DIR}/dist_finetune_runs)
    set_tests_properties(dist.odm_finetune_two_ranks PROPERTIES
      PASS_REGULAR_EXPRESSION "dist finetune: ok" TIMEOUT 300 PROCESSORS 2)
    add_test(NAME dist.odm_dt_two_ranks
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/dist/dt.sh $<TARGET_FILE:odm_trainer>
              $<TARGET_FILE:pretrain_fixture_datasets> ${CMAKE_CURRENT_BINARY_DIR}/dist_dt_runs)
    set_tests_properties(dist.odm_dt_two_ranks PROPERTIES
      PASS_REGULAR_EXPRESSION "dist dt: ok" TIMEOUT 300 PROCESSORS 2)
  endif()
  # odm train --algo dt end to end: Ctrl-C and --resume byte-identical, NaN, eval, bad input.
  add_test(NAME trainer.dt_end_to_end
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/trainer/dt_end_to_end.sh $<TARGET_FILE:odm_trainer>
            $<TARGET_FILE:pretrain_fixture_datasets>)
  set_tests_properties(trainer.dt_end_to_end PROPERTIES TIMEOUT 300)
  # odm finetune (issue 16): a tiny model pretrained there beats wo pretrain and Random on the
  # reacher at the same budget; a new body; Ctrl-C and --resume byte-identical; NaN; bad input.
  add_test(NAME trainer.finetune_end_to_end
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/trainer/finetune_end_to_end.sh $<TARGET_FILE:odm_trainer>
            $<TARGET_FILE:pretrain_fixture_datasets>)
  set_tests_properties(trainer.finetune_end_to_end PROPERTIES TIMEOUT 300)
  # scripts/main.sh (the README's main job) at QUICK=tiny sizes: the pipeline's plumbing, a stop
  # and its continuation, reruns skipping finished phases (about 10 s of CPU). Not under the sanitizers:
  # what it adds is the script's, and each command it runs has its own sanitized test.
  if(TARGET odm_mujoco AND NOT ODM_SANITIZED)
    add_test(NAME trainer.main_job_plumbing
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/trainer/main_job_plumbing.sh $<TARGET_FILE:odm_trainer>
              ${CMAKE_CURRENT_BINARY_DIR}/main_job_plumbing_out)
    set_tests_properties(trainer.main_job_plumbing PROPERTIES
      PASS_REGULAR_EXPRESSION "main job plumbing: ok" TIMEOUT 300)
  endif()
  # odm finetune --unimal: one ODM policy on three Unimal bodies at once; per-body logs and
  # evaluations; the folder and the list forms agree; Ctrl-C and --resume exact; bad input.
  if(TARGET odm_mujoco AND EXISTS "${ODM_DATA_DIR}/unimal-100/xml")
    add_test(NAME trainer.finetune_bodies
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/trainer/finetune_bodies.sh $<TARGET_FILE:odm_trainer>
              ${ODM_DATA_DIR}/unimal-100/xml)
    set_tests_properties(trainer.finetune_bodies PROPERTIES PASS_REGULAR_EXPRESSION "finetune bodies: ok" TIMEOUT 300)
  endif()
endif()
add_executable(pretrain_loss_golden_dump pretrain_loss_golden_dump.cpp)
target_include_directories(pretrain_loss_golden_dump PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pretrain_loss_golden_dump PRIVATE odm::odm odm_warnings)
add_test(NAME torch.pretrain_loss
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/torch/check_pretrain_loss.sh $<TARGET_FILE:pretrain_loss_golden_dump>)
set_tests_properties(torch.pretrain_loss PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)

# The Decision Transformer (docs/design/0070): gradient check, causal structure, bad input.
# And DT on a small noisy-expert reacher dataset: beats Random, follows its target return (seconds).
odm_test_group(dt_tests FILES model_dt_test rl_dt_learning_test)
add_executable(dt_golden_dump dt_golden_dump.cpp)
target_include_directories(dt_golden_dump PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dt_golden_dump PRIVATE odm::odm odm_warnings)
add_test(NAME torch.dt_golden
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/torch/check_dt_golden.sh $<TARGET_FILE:dt_golden_dump>)
set_tests_properties(torch.dt_golden PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)

# The longest script tests start first: on a fresh clone ctest has no timing record and runs in
# test order, which left these (the last added) running alone at the end of a -j2 run. COST
# orders them ahead of the short ones, which then fill the other core.
foreach(t faults.odm_trainer trainer.pretrain_end_to_end example.odm_collect_and_resume
    trainer.finetune_end_to_end example.odm_resume_is_exact_ant example.odm_interrupt_and_resume_hopper
    example.odm_interrupt_and_resume consumer.find_package_and_add_subdirectory)
  if(TEST ${t})
    set_tests_properties(${t} PROPERTIES COST 100)
  endif()
endforeach()

# odm_input_facing_tests: what the sanitizer half of CI builds (scripts/test_sanitized.sh): the
# trainer and every group of input-facing test files, where their dependencies were found. One
# target, so make builds them in parallel (targets named on its command line go one at a time).
add_custom_target(odm_input_facing_tests)
foreach(t odm_trainer env_info run_tests io_tests rl_input_tests mujoco_input_tests data_file_tests
    mujoco_render_test pretrain_fixture_datasets)
  if(TARGET ${t})
    add_dependencies(odm_input_facing_tests ${t})
  endif()
endforeach()
