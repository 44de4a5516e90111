# sim/physics: the twin's MuJoCo physics, and the scenario loader (its
# sources sit one folder up, beside scenario.proto).
find_package(mujoco CONFIG REQUIRED)
# Debian's mujocoTargets.cmake also lists /usr/include/libqhull_r/, which
# only exists with libqhull-dev installed (the public headers do not need
# it); CMake refuses a missing include directory, so keep the existing ones.
get_target_property(_mujoco_includes mujoco::mujoco INTERFACE_INCLUDE_DIRECTORIES)
set(_mujoco_existing_includes)
foreach(_dir IN LISTS _mujoco_includes)
  if(EXISTS "${_dir}")
    list(APPEND _mujoco_existing_includes "${_dir}")
  endif()
endforeach()
set_target_properties(mujoco::mujoco PROPERTIES
  INTERFACE_INCLUDE_DIRECTORIES "${_mujoco_existing_includes}")

visforce_library(visforce_sim_scenario
  SOURCES ../scenario_loader.cc ../twin_errors.cc
  HEADERS ../scenario_loader.h ../twin_errors.h
  DEPS visforce_scenario_proto visforce_cell_truth visforce_geometry_proto
       visforce_kinematics visforce_service_kit_core Eigen3::Eigen absl::status
       absl::statusor absl::strings absl::str_format)

visforce_test(scenario_test
  SOURCES ../scenario_loader_test.cc
  DEPS visforce_sim_scenario)
target_compile_definitions(scenario_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

visforce_library(visforce_sim_physics
  SOURCES model_xml.cc cell_physics.cc
  HEADERS model_xml.h cell_physics.h
  DEPS visforce_sim_scenario visforce_cell_truth visforce_geometry_proto
       visforce_kinematics mujoco::mujoco Eigen3::Eigen absl::status
       absl::statusor absl::strings absl::str_format)

visforce_test(physics_test
  SOURCES physics_test.cc
  DEPS visforce_sim_physics)
target_compile_definitions(physics_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
