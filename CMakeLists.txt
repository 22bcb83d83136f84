cmake_minimum_required(VERSION 3.25)
project(odm VERSION 0.1.0 DESCRIPTION "Online Decision MetaMorphFormer toolkit" LANGUAGES CXX)

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)  # the kernel thread pool and VectorEnv use std::thread

# The library: headers only. No optimisation or -march flags here; they would leak into every
# consumer (and -ffast-math would break their NaN checks). CMakePresets.json carries them.
add_library(odm INTERFACE)
add_library(odm::odm ALIAS odm)
target_include_directories(odm INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(odm INTERFACE cxx_std_20)
target_link_libraries(odm INTERFACE Eigen3::Eigen Threads::Threads)

# odm::hdf5: the dataset files (include/odm/data/*_file.hpp) through the HDF5 C library
# (Debian: libhdf5-dev). Optional: everything else, the dataset types and sampler included, builds
# and tests without it.
option(ODM_WITH_HDF5 "Build odm::hdf5 (dataset files) when the HDF5 C library is found" ON)
if(ODM_WITH_HDF5)
  enable_language(C)  # FindHDF5 checks the library with a C test program
  find_package(HDF5 COMPONENTS C)
endif()
if(ODM_WITH_HDF5 AND HDF5_FOUND)
  add_library(odm_hdf5 INTERFACE)
  add_library(odm::hdf5 ALIAS odm_hdf5)
  set_target_properties(odm_hdf5 PROPERTIES EXPORT_NAME hdf5)
  target_link_libraries(odm_hdf5 INTERFACE odm HDF5::HDF5)
  set(ODM_HAS_HDF5 ON)
else()
  set(ODM_HAS_HDF5 OFF)
endif()

# odm::mpi: data-parallel training over MPI (include/odm/dist/mpi_communicator.hpp; Debian:
# libopenmpi-dev). Optional: without it the core, the trainers and the tests build and run as
# single processes, unchanged.
option(ODM_WITH_MPI "Build odm::mpi (data-parallel training) when an MPI library is found" ON)
if(ODM_WITH_MPI)
  find_package(MPI COMPONENTS CXX)
endif()
if(ODM_WITH_MPI AND MPI_CXX_FOUND)
  add_library(odm_mpi INTERFACE)
  add_library(odm::mpi ALIAS odm_mpi)
  set_target_properties(odm_mpi PROPERTIES EXPORT_NAME mpi)
  target_link_libraries(odm_mpi INTERFACE odm MPI::MPI_CXX)
  target_compile_definitions(odm_mpi INTERFACE ODM_WITH_MPI=1)
  set(ODM_HAS_MPI ON)
else()
  set(ODM_HAS_MPI OFF)
endif()

if(CMAKE_CURRENT_SOURCE_DIR STREQUAL CMAKE_SOURCE_DIR)
  set(ODM_IS_TOP_LEVEL ON)
else()
  set(ODM_IS_TOP_LEVEL OFF)
endif()
option(ODM_BUILD_TESTS "Build odm's tests" ${ODM_IS_TOP_LEVEL})
option(ODM_BUILD_EXAMPLES "Build odm's examples" ${ODM_IS_TOP_LEVEL})
option(ODM_BUILD_BENCHMARKS "Build odm's benchmarks" ${ODM_IS_TOP_LEVEL})
# Set by the sanitize preset: the script tests that train whole runs take smaller budgets there,
# where every iteration runs several times slower (docs/design/0047).
option(ODM_SANITIZED "This build is the sanitize preset's" OFF)

if(ODM_IS_TOP_LEVEL)
  set(CMAKE_CXX_EXTENSIONS OFF)
  find_program(ODM_CCACHE ccache)
  if(ODM_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
    set(CMAKE_CXX_COMPILER_LAUNCHER ${ODM_CCACHE})
  endif()
endif()

# Warnings for odm's own targets (not exported).
add_library(odm_warnings INTERFACE)
# GCC 12 reports its own _mm512_undefined_* intrinsics, inlined from Eigen's AVX-512 code, as
# uninitialized (GCC bug 105593, fixed in 13); pragmas cannot scope warnings raised after inlining.
target_compile_options(odm_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
  $<$<AND:$<CXX_COMPILER_ID:GNU>,$<VERSION_LESS:$<CXX_COMPILER_VERSION>,13>>:-Wno-uninitialized;-Wno-maybe-uninitialized>)

# Where the Unimal-100 bodies are, for the tests and benchmarks (they skip when absent): the
# repository's data/unimal-100 when scripts/fetch_unimal.sh has filled it, else the copy beside
# the repository (../shared/data/unimal-100, this development machine's). -DODM_DATA_DIR=<folder
# holding unimal-100/> overrides. Set here, before the subdirectories, so all of them see it.
if(NOT DEFINED ODM_DATA_DIR)
  if(EXISTS "${PROJECT_SOURCE_DIR}/data/unimal-100/xml")
    set(ODM_DATA_DIR "${PROJECT_SOURCE_DIR}/data")
  else()
    get_filename_component(ODM_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)
  endif()
endif()
message(STATUS "odm: Unimal bodies for the tests and benchmarks from ${ODM_DATA_DIR}/unimal-100")

set(ODM_CMAKE_DIR ${CMAKE_INSTALL_DATADIR}/cmake/odm)  # where the package files go (examples add some)
if(ODM_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(ODM_BUILD_TESTS)  # after the examples: some tests run them
  enable_testing()
  add_subdirectory(tests)
endif()
if(ODM_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()

# odm_test_programs: every target the tests and examples define, which scripts/test.sh builds
# (not the benchmarks, which no test runs). One target, because the Makefile generator builds the
# targets named on one command line one after another (its top-level Makefile is .NOTPARALLEL):
# named one by one, a target of one file left the second core idle (docs/design/0059).
function(odm_targets_below dir out)
  get_property(found DIRECTORY ${dir} PROPERTY BUILDSYSTEM_TARGETS)
  get_property(subdirs DIRECTORY ${dir} PROPERTY SUBDIRECTORIES)
  foreach(sub IN LISTS subdirs)
    odm_targets_below(${sub} below)
    list(APPEND found ${below})
  endforeach()
  set(${out} ${found} PARENT_SCOPE)
endfunction()
if(ODM_IS_TOP_LEVEL AND (ODM_BUILD_TESTS OR ODM_BUILD_EXAMPLES))
  add_custom_target(odm_test_programs)
  foreach(dir tests examples)
    if(NOT IS_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/${dir})
      continue()
    endif()
    odm_targets_below(${CMAKE_CURRENT_SOURCE_DIR}/${dir} targets)
    foreach(t IN LISTS targets)
      get_target_property(type ${t} TYPE)
      if(NOT type STREQUAL "INTERFACE_LIBRARY")
        add_dependencies(odm_test_programs ${t})
      endif()
    endforeach()
  endforeach()
endif()

# Installation: headers, the exported target, and a package config with its version file, so a
# host project can find_package(odm 0.1) or add_subdirectory() this tree. With the examples
# built, also the MuJoCo adapter (component `mujoco`, target odm::mujoco), the body files
# (share/odm/bodies) and the `odm` trainer (bin/odm): examples/CMakeLists.txt.
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS odm EXPORT odmTargets)
install(EXPORT odmTargets NAMESPACE odm:: DESTINATION ${ODM_CMAKE_DIR})
set(ODM_INSTALL_BODY_DIR ${CMAKE_INSTALL_DATADIR}/odm/bodies)
if(ODM_HAS_HDF5)  # a component of its own: find_package(odm COMPONENTS hdf5)
  install(TARGETS odm_hdf5 EXPORT odmHdf5Targets)
  install(EXPORT odmHdf5Targets NAMESPACE odm:: DESTINATION ${ODM_CMAKE_DIR})
endif()
if(ODM_HAS_MPI)  # find_package(odm COMPONENTS mpi)
  install(TARGETS odm_mpi EXPORT odmMpiTargets)
  install(EXPORT odmMpiTargets NAMESPACE odm:: DESTINATION ${ODM_CMAKE_DIR})
endif()
configure_package_config_file(cmake/odmConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/odmConfig.cmake INSTALL_DESTINATION ${ODM_CMAKE_DIR}
  PATH_VARS ODM_INSTALL_BODY_DIR)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/odmConfigVersion.cmake
  COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/odmConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/odmConfigVersion.cmake DESTINATION ${ODM_CMAKE_DIR})
