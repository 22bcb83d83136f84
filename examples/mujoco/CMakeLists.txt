# The MuJoCo adapter (Debian's libmujoco-dev 2.2.2): header-only, in odm_mujoco/, as the INTERFACE
# target odm_mujoco; the library under include/odm never includes MuJoCo.
option(ODM_BUILD_MUJOCO "Build the MuJoCo adapter, its tests and benchmarks when MuJoCo is found" ON)
if(NOT ODM_BUILD_MUJOCO)
  message(STATUS "odm: MuJoCo adapter off (ODM_BUILD_MUJOCO=OFF)")
  return()
endif()
find_path(MUJOCO_INCLUDE_DIR mujoco/mujoco.h)
find_library(MUJOCO_LIBRARY mujoco)
if(NOT MUJOCO_INCLUDE_DIR OR NOT MUJOCO_LIBRARY OR NOT EXISTS "${MUJOCO_INCLUDE_DIR}/mujoco/mujoco.h")
  message(STATUS "odm: MuJoCo not found (need mujoco/mujoco.h and libmujoco; Debian: apt install "
                 "libmujoco-dev): the MuJoCo adapter, its tests and benchmarks are not built")
  return()
endif()
message(STATUS "odm: MuJoCo adapter enabled (${MUJOCO_LIBRARY})")

add_library(odm_mujoco INTERFACE)
target_include_directories(odm_mujoco INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_include_directories(odm_mujoco SYSTEM INTERFACE ${MUJOCO_INCLUDE_DIR})
target_link_libraries(odm_mujoco INTERFACE odm::odm ${MUJOCO_LIBRARY})
target_compile_definitions(odm_mujoco INTERFACE
  ODM_MUJOCO_BODY_DIR="${CMAKE_CURRENT_SOURCE_DIR}/bodies")

# Where the Unimal-100 bodies are (tests skip when absent; users pass their own folder).
set(ODM_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH
    "Folder holding unimal-100/ (optional test data)")

add_executable(env_info env_info.cpp)
target_link_libraries(env_info PRIVATE odm_mujoco odm_warnings)

add_executable(unimal_episode_lengths unimal_episode_lengths.cpp)
target_link_libraries(unimal_episode_lengths PRIVATE odm_mujoco odm_warnings)
