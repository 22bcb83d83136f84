add_executable(fit_function fit_function/main.cpp)
target_link_libraries(fit_function PRIVATE odm::odm odm_warnings)

add_subdirectory(mujoco)
