# Project-wide helpers: warnings, libraries, tests, benchmarks, proto
# generation.

# Developer convenience while several people edit the tree at once: with
# -DVISFORCE_SKIP_INCOMPLETE=ON a target whose sources are not all there yet
# is skipped with a warning instead of failing the configure. Off by default
# (and in CI): a missing source is an error.
option(VISFORCE_SKIP_INCOMPLETE "Skip targets with missing sources" OFF)
function(_visforce_sources_missing out)
  set(${out} FALSE PARENT_SCOPE)
  if(NOT VISFORCE_SKIP_INCOMPLETE)
    return()
  endif()
  foreach(src ${ARGN})
    if(NOT IS_ABSOLUTE "${src}")
      set(src "${CMAKE_CURRENT_SOURCE_DIR}/${src}")
    endif()
    if(NOT EXISTS "${src}")
      message(WARNING "skipping a target: ${src} does not exist yet")
      set(${out} TRUE PARENT_SCOPE)
      return()
    endif()
  endforeach()
endfunction()

# Warnings for our own code (generated code and system headers are exempt).
set(VISFORCE_WARNINGS -Wall -Wextra -Wpedantic -Wno-sign-compare)

# visforce_library(NAME SOURCES ... [HEADERS ...] [DEPS ...])
# Sources are listed explicitly; includes are rooted at the repository top
# ("libs/geometry/transform.h").
function(visforce_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;HEADERS;DEPS" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES} ${ARG_HEADERS})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_compile_options(${name} PRIVATE ${VISFORCE_WARNINGS})
  target_link_libraries(${name} PUBLIC ${ARG_DEPS})
endfunction()

# visforce_test(NAME SOURCES ... [DEPS ...] [LABELS ...] [RUN_SERIAL])
# RUN_SERIAL: ctest runs each of its tests with no other test beside it
# (the real-time cell twin: with another twin, or heavy unit tests, on the
# other core its RSI link missed cycles and dropped).
# A GoogleTest binary; each TEST becomes its own ctest entry so ctest -j runs
# them in parallel.
function(visforce_test name)
  cmake_parse_arguments(ARG "RUN_SERIAL" "" "SOURCES;DEPS;LABELS" ${ARGN})
  _visforce_sources_missing(missing ${ARG_SOURCES})
  if(missing)
    return()
  endif()
  add_executable(${name} ${ARG_SOURCES})
  set_target_properties(${name} PROPERTIES
    RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/tests")
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_options(${name} PRIVATE ${VISFORCE_WARNINGS})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gmock GTest::gtest_main)
  if(NOT ARG_LABELS)
    set(ARG_LABELS unit)
  endif()
  set(serial)
  if(ARG_RUN_SERIAL)
    set(serial RUN_SERIAL TRUE)
  endif()
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST
    PROPERTIES LABELS "${ARG_LABELS}" TIMEOUT 300 ${serial})
endfunction()

# visforce_bench(NAME SOURCES ... [DEPS ...])
# A benchmark or accuracy harness (bench/; run by scripts/bench, not by
# ctest), built into ${CMAKE_BINARY_DIR}/bench. VISFORCE_SOURCE_DIR lets it
# find the scenarios in the source tree.
function(visforce_bench name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  set_target_properties(${name} PROPERTIES
    RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/bench")
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_options(${name} PRIVATE ${VISFORCE_WARNINGS})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS})
  target_compile_definitions(${name} PRIVATE
    VISFORCE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endfunction()

# visforce_proto_library(NAME PROTOS ... IMPORT_DIRS ... [GRPC] [DEPS ...])
# Runs protoc (and the gRPC C++ plugin with GRPC) on the listed files, each
# given relative to the first IMPORT_DIR, into ${CMAKE_BINARY_DIR}/gen.
# With GRPC the message code is also a library of its own, NAME_messages,
# which needs protobuf only: code that uses the messages but no service
# (libs/, the twin's real-time core) links that and stays free of gRPC.
# DEPS of a GRPC library should then be other libraries' _messages.
function(visforce_proto_library name)
  cmake_parse_arguments(ARG "GRPC" "" "PROTOS;IMPORT_DIRS;DEPS" ${ARGN})
  set(gen_dir "${CMAKE_BINARY_DIR}/gen")
  file(MAKE_DIRECTORY "${gen_dir}")
  list(GET ARG_IMPORT_DIRS 0 root)
  set(import_flags)
  foreach(dir ${ARG_IMPORT_DIRS})
    list(APPEND import_flags "-I${dir}")
  endforeach()
  set(message_srcs)
  set(grpc_srcs)
  foreach(rel ${ARG_PROTOS})
    string(REGEX REPLACE "\\.proto$" "" stem "${rel}")
    set(outs "${gen_dir}/${stem}.pb.cc" "${gen_dir}/${stem}.pb.h")
    list(APPEND message_srcs ${outs})
    set(plugin_flags)
    if(ARG_GRPC)
      set(grpc_outs "${gen_dir}/${stem}.grpc.pb.cc" "${gen_dir}/${stem}.grpc.pb.h")
      list(APPEND outs ${grpc_outs})
      list(APPEND grpc_srcs ${grpc_outs})
      set(plugin_flags "--grpc_out=${gen_dir}"
        "--plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>")
    endif()
    add_custom_command(
      OUTPUT ${outs}
      COMMAND protobuf::protoc ${import_flags} "--cpp_out=${gen_dir}"
              ${plugin_flags} "${root}/${rel}"
      DEPENDS "${root}/${rel}" protobuf::protoc
      COMMENT "protoc ${rel}"
      VERBATIM)
  endforeach()
  set(messages ${name})
  if(ARG_GRPC)
    set(messages ${name}_messages)
  endif()
  add_library(${messages} STATIC ${message_srcs})
  # Generated code is not ours to warn about: include it as a system path.
  target_include_directories(${messages} SYSTEM PUBLIC "${gen_dir}")
  target_link_libraries(${messages} PUBLIC protobuf::libprotobuf ${ARG_DEPS})
  if(ARG_GRPC)
    add_library(${name} STATIC ${grpc_srcs})
    target_link_libraries(${name} PUBLIC ${messages} gRPC::grpc++)
  endif()
endfunction()
