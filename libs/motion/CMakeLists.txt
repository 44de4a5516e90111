# Robot motion over KUKA RSI as pure state machines (no sockets, threads or
# clock): RsiControl runs every motion's law (joint, linear, trajectory,
# guided approach, pin-guided insertion) with stops, faults, RSI session
# handling and the safety monitors.
visforce_library(visforce_motion
  SOURCES approach.cc cartesian.cc cell_model.cc insert.cc motion_types.cc moves.cc
          path_law.cc rsi_control.cc
  HEADERS approach.h cartesian.h cell_model.h insert.h motion_law.h motion_types.h
          moves.h path_law.h rsi_control.h
  DEPS visforce_trajectory visforce_kinematics visforce_drivers_rsi
       visforce_force visforce_geometry visforce_realtime
       Eigen3::Eigen absl::status absl::statusor absl::strings
       absl::str_format)

# Judged against the twin's KR C4 model (sim/devices), the independent truth.
visforce_test(motion_test
  SOURCES approach_test.cc insert_test.cc moves_test.cc rsi_control_test.cc
  DEPS visforce_motion visforce_sim_devices visforce_sim_scenario)
target_compile_definitions(motion_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
