# The Python stubs of protos/visforce/v1 for clients/python/mes_client.py,
# generated at build time into build/clients/python (never committed) with
# Debian's python3-grpc-tools.
find_program(VISFORCE_DEBIAN_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
set(_visforce_py_out ${CMAKE_BINARY_DIR}/clients/python)
set(_visforce_py_protos calibration cellsim common coordinator metrology
    motion planning sensor tracking)
set(_visforce_py_sources)
set(_visforce_py_outputs)
foreach(p IN LISTS _visforce_py_protos)
  list(APPEND _visforce_py_sources ${PROJECT_SOURCE_DIR}/protos/visforce/v1/${p}.proto)
  list(APPEND _visforce_py_outputs
       ${_visforce_py_out}/visforce/v1/${p}_pb2.py
       ${_visforce_py_out}/visforce/v1/${p}_pb2_grpc.py)
endforeach()
add_custom_command(
  OUTPUT ${_visforce_py_outputs}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${_visforce_py_out}
  COMMAND ${VISFORCE_DEBIAN_PYTHON3} -m grpc_tools.protoc
          -I${PROJECT_SOURCE_DIR}/protos --python_out=${_visforce_py_out}
          --grpc_python_out=${_visforce_py_out} ${_visforce_py_sources}
  DEPENDS ${_visforce_py_sources}
  COMMENT "Python stubs of protos/visforce/v1 (grpc_tools.protoc)"
  VERBATIM)
add_custom_target(visforce_python_stubs ALL DEPENDS ${_visforce_py_outputs})
