# Wire codecs and small socket helpers for the cell's devices: KUKA RSI (XML
# over UDP), ATI Net F/T RDT (binary, big-endian, UDP) and OptiTrack NatNet
# (binary, little-endian, UDP). Pure C++: no gRPC, no Prometheus.

visforce_library(visforce_drivers_udp
  SOURCES udp/udp_socket.cc common/thread_priority.cc
  HEADERS udp/udp_socket.h common/thread_priority.h
  DEPS absl::status absl::statusor absl::strings absl::time absl::span)

visforce_test(udp_test
  SOURCES udp/udp_socket_test.cc
  DEPS visforce_drivers_udp)

visforce_library(visforce_drivers_rsi
  SOURCES rsi/mini_xml.cc rsi/rsi_codec.cc rsi/rsi_server.cc
  HEADERS rsi/mini_xml.h rsi/rsi_codec.h rsi/rsi_server.h
  DEPS visforce_drivers_udp absl::status absl::statusor absl::strings
       absl::str_format absl::synchronization absl::time Threads::Threads)

# The codec's CartesianPose <-> geometry::KukaFrame (the codec itself stays
# free of the geometry library).
visforce_library(visforce_drivers_rsi_kuka_frame
  SOURCES rsi/kuka_frame.cc
  HEADERS rsi/kuka_frame.h
  DEPS visforce_drivers_rsi visforce_geometry)

visforce_test(rsi_test
  SOURCES rsi/rsi_codec_test.cc rsi/rsi_server_test.cc rsi/kuka_frame_test.cc
  DEPS visforce_drivers_rsi visforce_drivers_rsi_kuka_frame)

visforce_library(visforce_drivers_netft
  SOURCES netft/rdt_codec.cc netft/rdt_client.cc
  HEADERS netft/rdt_codec.h netft/rdt_client.h common/byte_io.h
  DEPS visforce_drivers_udp Eigen3::Eigen absl::status absl::statusor
       absl::strings absl::span absl::synchronization absl::time
       Threads::Threads)

visforce_test(netft_test
  SOURCES netft/rdt_codec_test.cc netft/rdt_client_test.cc
  DEPS visforce_drivers_netft)

visforce_library(visforce_drivers_natnet
  SOURCES natnet/natnet_codec.cc natnet/natnet_client.cc
  HEADERS natnet/natnet_codec.h natnet/natnet_client.h common/byte_io.h
  DEPS visforce_drivers_udp Eigen3::Eigen absl::status absl::statusor
       absl::strings absl::span absl::synchronization absl::time
       Threads::Threads)

visforce_test(natnet_test
  SOURCES natnet/natnet_codec_test.cc natnet/natnet_client_test.cc
  DEPS visforce_drivers_natnet)

# libFuzzer targets, only with clang. The codec sources are compiled into each
# fuzzer so they carry the coverage instrumentation.
if(CMAKE_CXX_COMPILER_ID MATCHES Clang)
  function(visforce_drivers_fuzzer name)
    add_executable(${name} ${ARGN})
    target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
    target_compile_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined
                           -fno-sanitize-recover=undefined -g)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_libraries(${name} PRIVATE Eigen3::Eigen absl::status
                          absl::statusor absl::strings absl::str_format)
  endfunction()
  visforce_drivers_fuzzer(rsi_fuzz fuzz/rsi_fuzz.cc rsi/mini_xml.cc
                          rsi/rsi_codec.cc)
  visforce_drivers_fuzzer(netft_fuzz fuzz/netft_fuzz.cc netft/rdt_codec.cc)
  visforce_drivers_fuzzer(natnet_fuzz fuzz/natnet_fuzz.cc
                          natnet/natnet_codec.cc)
endif()
