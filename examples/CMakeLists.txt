add_executable(fit_function fit_function/main.cpp)
target_link_libraries(fit_function PRIVATE odm::odm odm_warnings)

# The library guide's examples (docs/guide.md): PPO on the pure C++ reacher, and a user's own
# environment type trained with the same PPO.
find_package(Threads REQUIRED)
foreach(name ppo_reacher own_environment)
  add_executable(${name} ${name}/main.cpp)
  target_link_libraries(${name} PRIVATE odm::odm odm_warnings Threads::Threads)
endforeach()

add_subdirectory(mujoco)

# odm: the example trainer (train / eval subcommands) on the pure C++ bodies. The target is
# odm_trainer because `odm` is the library; the program is called odm.
add_executable(odm_trainer trainer/main.cpp trainer/pretrain_command.cpp trainer/metamorph_command.cpp
  trainer/dt_command.cpp trainer/finetune_command.cpp)
set_target_properties(odm_trainer PROPERTIES OUTPUT_NAME odm)
# Commands that instantiate the same templates compile as one unit (CMake's unity build, grouped):
# odm train and odm collect share PPO on the MLP over the same vector environments, odm pretrain
# and odm finetune the ODM model's graphs, MetaMorph and the Decision Transformer the transformer
# stack and the evaluation path. Measured with g++ 12 -O2 (user CPU, loaded machine):
# main + collect 166 s apart, 96 s as one unit; pretrain + finetune 150 s apart, 92 s as one
# (docs/design/0059). -DODM_UNITY_TRAINER=OFF compiles each command alone.
option(ODM_UNITY_TRAINER "compile the trainer's commands in the groups that share instantiations" ON)
if(ODM_UNITY_TRAINER)
  set_target_properties(odm_trainer PROPERTIES UNITY_BUILD ON UNITY_BUILD_MODE GROUP)
  set_source_files_properties(trainer/main.cpp trainer/collect_command.cpp PROPERTIES UNITY_GROUP ppo_mlp)
  set_source_files_properties(trainer/pretrain_command.cpp trainer/finetune_command.cpp PROPERTIES UNITY_GROUP odm_model)
  set_source_files_properties(trainer/metamorph_command.cpp trainer/dt_command.cpp PROPERTIES UNITY_GROUP transformers)
endif()
target_link_libraries(odm_trainer PRIVATE odm::odm odm_warnings Threads::Threads)
# odm pretrain reads dataset files through odm::hdf5 when it is built.
if(TARGET odm_hdf5)
  target_link_libraries(odm_trainer PRIVATE odm_hdf5)
  target_compile_definitions(odm_trainer PRIVATE ODM_EXAMPLES_HDF5)
endif()
# The per-body settings files go beside the binary (settings/), where it looks for them
# (examples/trainer/body_settings.hpp): no source path is compiled in.
file(GLOB ODM_BODY_SETTINGS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/trainer/settings/*.cfg)
foreach(f ${ODM_BODY_SETTINGS})
  get_filename_component(n ${f} NAME)
  configure_file(${f} ${CMAKE_CURRENT_BINARY_DIR}/settings/${n} COPYONLY)
endforeach()
# With the MuJoCo adapter built, the trainer also runs the MuJoCo bodies and Unimal files.
if(TARGET odm_mujoco)
  target_link_libraries(odm_trainer PRIVATE odm_mujoco)
  target_compile_definitions(odm_trainer PRIVATE ODM_EXAMPLES_MUJOCO)
  # odm generate: the body generator in a unit of its own, without the PPO and model headers.
  target_sources(odm_trainer PRIVATE trainer/generate_command.cpp)
endif()
# With odm::mpi, `mpirun -np N odm train ...` trains data-parallel (examples/trainer/job.hpp).
if(TARGET odm_mpi)
  target_link_libraries(odm_trainer PRIVATE odm_mpi)
endif()
# odm collect and odm dataset: datasets through odm::hdf5, in a translation unit of their own
# (compiled beside main.cpp, not into it). Without HDF5 they say what they lack.
if(TARGET odm_hdf5)
  target_sources(odm_trainer PRIVATE trainer/collect_command.cpp)
  target_link_libraries(odm_trainer PRIVATE odm_hdf5)
  target_compile_definitions(odm_trainer PRIVATE ODM_EXAMPLES_HDF5)
endif()
# odm render: MuJoCo's renderer in an OSMesa (software OpenGL) context, headless. Optional: without
# OSMesa the trainer builds and `odm render` says what it lacks (docs/design/0065).
option(ODM_BUILD_RENDER "Build odm render when MuJoCo and OSMesa are found" ON)
if(TARGET odm_mujoco AND ODM_BUILD_RENDER)
  find_path(OSMESA_INCLUDE_DIR GL/osmesa.h)
  find_library(OSMESA_LIBRARY OSMesa)
  if(OSMESA_INCLUDE_DIR AND OSMESA_LIBRARY)
    message(STATUS "odm: odm render enabled (${OSMESA_LIBRARY})")
    add_library(odm_render INTERFACE)
    target_include_directories(odm_render SYSTEM INTERFACE ${OSMESA_INCLUDE_DIR})
    target_link_libraries(odm_render INTERFACE odm_mujoco ${OSMESA_LIBRARY})
    target_compile_definitions(odm_render INTERFACE ODM_EXAMPLES_RENDER)
    target_link_libraries(odm_trainer PRIVATE odm_render)
  else()
    message(STATUS "odm: OSMesa not found (GL/osmesa.h, libOSMesa; Debian: apt install libosmesa6-dev): "
                   "odm render is not built in")
  endif()
endif()
# Installed as bin/odm; it finds its bodies from where it runs (odm_mujoco/bodies.hpp).
install(TARGETS odm_trainer RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# and its body files from ../share/odm/settings (examples/trainer/body_settings.hpp).
install(FILES ${ODM_BODY_SETTINGS} DESTINATION ${CMAKE_INSTALL_DATADIR}/odm/settings)
