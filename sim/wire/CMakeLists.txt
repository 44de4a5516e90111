# sim/wire: the twin's devices on UDP — KUKA RSI controller, ATI Net F/T box
# and OptiTrack Motive server — each on its own thread(s), wall-clock paced.
visforce_library(visforce_sim_wire
  SOURCES truth_source.cc realtime.cc kuka_rsi_emulator.cc netft_emulator.cc
          motive_emulator.cc
  HEADERS truth_source.h realtime.h kuka_rsi_emulator.h netft_emulator.h
          motive_emulator.h
  DEPS visforce_sim_devices visforce_drivers_rsi visforce_drivers_netft
       visforce_drivers_natnet visforce_drivers_udp absl::function_ref
       absl::synchronization absl::time absl::status absl::statusor
       absl::strings Threads::Threads)

visforce_test(sim_wire_test
  SOURCES kuka_rsi_emulator_test.cc netft_emulator_test.cc
          motive_emulator_test.cc realtime_test.cc truth_source_test.cc
  DEPS visforce_sim_wire)
