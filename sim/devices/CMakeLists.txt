# sim/devices: the twin's device models (KR C4 RSI side with servo, Net F/T,
# Motive tracker). Pure and deterministic with a seed: no sockets, no threads.
visforce_library(visforce_sim_devices
  SOURCES robot_controller.cc ft_sensor.cc tracker.cc
  HEADERS robot_controller.h ft_sensor.h tracker.h seeding.h
  DEPS visforce_scenario_proto visforce_sim_scenario visforce_cell_truth visforce_geometry_proto
       visforce_kinematics visforce_registration visforce_drivers_rsi
       visforce_drivers_rsi_kuka_frame visforce_drivers_netft Eigen3::Eigen
       absl::status absl::statusor absl::strings absl::str_format)

visforce_test(sim_devices_test
  SOURCES robot_controller_test.cc ft_sensor_test.cc tracker_test.cc
          scenario_devices_test.cc fake_cell_truth.h
  DEPS visforce_sim_devices)
target_compile_definitions(sim_devices_test PRIVATE
  VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
