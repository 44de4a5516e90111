# The cell twin. scenario.proto is its ground truth; physics/ (MuJoCo),
# devices/ (robot servo, F/T and tracker models, pure), wire/ (RSI, RDT and
# NatNet emulators on UDP), and the cellsim binary.
visforce_proto_library(visforce_scenario_proto
  PROTOS sim/scenario.proto
  IMPORT_DIRS ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/protos
  DEPS visforce_api_proto_messages)

add_library(visforce_cell_truth INTERFACE)
target_include_directories(visforce_cell_truth INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(visforce_cell_truth INTERFACE visforce_geometry
  absl::statusor Eigen3::Eigen)

add_subdirectory(physics)
add_subdirectory(devices)
add_subdirectory(wire)

# The cell in real time: physics thread + the three wire emulators.
visforce_library(visforce_sim_realtime_cell
  SOURCES realtime_cell.cc
  HEADERS realtime_cell.h
  DEPS visforce_sim_physics visforce_sim_wire visforce_sim_devices
       visforce_service_kit_core absl::synchronization absl::strings
       Threads::Threads)

# The operator's hand with the probe (PlaceProbe, PivotProbe), pure.
visforce_library(visforce_sim_probe_motion
  SOURCES probe_motion.cc
  HEADERS probe_motion.h
  DEPS Eigen3::Eigen)

visforce_test(probe_motion_test
  SOURCES probe_motion_test.cc
  DEPS visforce_sim_probe_motion)

# Lockstep cell: physics + device models, no sockets, no threads.
visforce_library(visforce_sim_lockstep
  SOURCES lockstep.cc
  HEADERS lockstep.h
  DEPS visforce_sim_physics visforce_sim_devices absl::status
       absl::statusor absl::strings)

visforce_test(lockstep_test
  SOURCES lockstep_test.cc
  DEPS visforce_sim_lockstep)
target_compile_definitions(lockstep_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# Options of the cellsim binary (--config=FILE).
visforce_test(twin_errors_test
  SOURCES twin_errors_test.cc
  DEPS visforce_sim_lockstep visforce_sim_scenario)
target_compile_definitions(twin_errors_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

visforce_test(hand_eye_twin_test
  SOURCES hand_eye_twin_test.cc
  DEPS visforce_sim_lockstep visforce_sim_scenario visforce_calibration)
target_compile_definitions(hand_eye_twin_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

visforce_proto_library(visforce_cellsim_options_proto
  PROTOS sim/cellsim_options.proto
  IMPORT_DIRS ${PROJECT_SOURCE_DIR}
  DEPS visforce_server_options_proto)

visforce_library(visforce_cellsim_service
  SOURCES cellsim_service.cc
  HEADERS cellsim_service.h
  DEPS visforce_cellsim_options_proto visforce_api_proto visforce_service_kit
       visforce_sim_realtime_cell visforce_sim_scenario visforce_geometry_proto
       visforce_sim_probe_motion absl::synchronization absl::time
       absl::strings)
# The built-in default scenario (kDefaultScenarioPath) lives in the source
# tree.
target_compile_definitions(visforce_cellsim_service PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(visforce-cellsim cellsim_main.cc)
target_compile_options(visforce-cellsim PRIVATE ${VISFORCE_WARNINGS})
target_link_libraries(visforce-cellsim PRIVATE visforce_cellsim_service)

visforce_test(cellsim_service_test
  SOURCES cellsim_service_test.cc
  DEPS visforce_cellsim_service visforce_service_kit_client)

# The lockstep cell driven by libs/motion's RsiControl with the service's
# inputs (latest F/T record and tracker frame, with their ages).
visforce_library(visforce_sim_lockstep_motion
  SOURCES lockstep_motion.cc
  HEADERS lockstep_motion.h
  DEPS visforce_sim_lockstep visforce_sim_scenario visforce_motion
       visforce_force absl::status absl::statusor)

# One insertion trial on the lockstep twin against its truth (for the
# Monte-Carlo test and bench/insertion_bench).
visforce_library(visforce_sim_insertion_trial
  SOURCES insertion_trial.cc
  HEADERS insertion_trial.h
  DEPS visforce_sim_lockstep_motion visforce_sim_scenario visforce_motion
       visforce_kinematics visforce_geometry_proto absl::status
       absl::statusor absl::strings)

# One visually guided approach on the lockstep twin against its truth.
visforce_library(visforce_sim_approach_trial
  SOURCES approach_trial.cc
  HEADERS approach_trial.h
  DEPS visforce_sim_lockstep_motion visforce_sim_insertion_trial
       visforce_sim_scenario visforce_motion visforce_geometry absl::status
       absl::statusor absl::strings)

# MoveLinear and Approach on the lockstep twin, judged by its truth.
visforce_test(approach_lockstep_test
  SOURCES approach_lockstep_test.cc
  DEPS visforce_sim_approach_trial visforce_sim_scenario visforce_motion)
target_compile_definitions(approach_lockstep_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# The control laws (libs/motion) on the lockstep twin, judged by its truth.
visforce_test(motion_lockstep_test
  SOURCES motion_lockstep_test.cc
  DEPS visforce_sim_insertion_trial visforce_sim_scenario visforce_motion)
target_compile_definitions(motion_lockstep_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# The issue's Monte-Carlo insertion (50 trials in five tests) on the
# lockstep twin, judged by its truth.
visforce_test(insertion_monte_carlo_test
  SOURCES insertion_monte_carlo_test.cc
  DEPS visforce_sim_insertion_trial visforce_sim_scenario visforce_motion
       visforce_geometry visforce_kinematics)
target_compile_definitions(insertion_monte_carlo_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
