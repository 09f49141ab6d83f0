# The Python client package `semmap`, assembled in the build tree:
#   ${CMAKE_BINARY_DIR}/python/semmap/          the hand-written wrapper (copied from here)
#   ${CMAKE_BINARY_DIR}/python/semmap/v1/       messages and gRPC stubs generated from proto/semmap/v1
# so that `PYTHONPATH=${CMAKE_BINARY_DIR}/python /usr/bin/python3 -c "import semmap"` works.
# Generated code is never committed. Needs Debian's protobuf-compiler and
# protobuf-compiler-grpc (grpc_python_plugin); runs on python3-grpcio and
# python3-protobuf.
find_program(SEMMAP_GRPC_PYTHON_PLUGIN grpc_python_plugin REQUIRED
  DOC "gRPC's protoc plugin for Python (Debian: protobuf-compiler-grpc)")
set(SEMMAP_PYTHON3 /usr/bin/python3 CACHE FILEPATH
  "The interpreter the Python client is tested with (Debian's, which has python3-grpcio)")

set(python_root ${CMAKE_BINARY_DIR}/python)
set(python_package ${python_root}/semmap)
set(proto_root ${PROJECT_SOURCE_DIR}/proto)
set(python_protos types ingest query maps)

set(generated_python)
foreach(name ${python_protos})
  set(proto ${proto_root}/semmap/v1/${name}.proto)
  set(base ${python_package}/v1/${name})
  add_custom_command(
    OUTPUT ${base}_pb2.py ${base}_pb2.pyi ${base}_pb2_grpc.py
    COMMAND ${CMAKE_COMMAND} -E make_directory ${python_root}
    COMMAND protobuf::protoc
      --proto_path=${proto_root}
      --python_out=${python_root}
      --pyi_out=${python_root}
      --grpc_python_out=${python_root}
      --plugin=protoc-gen-grpc_python=${SEMMAP_GRPC_PYTHON_PLUGIN}
      ${proto}
    DEPENDS ${proto} protobuf::protoc
    COMMENT "protoc ${name}.proto (Python)"
    VERBATIM)
  list(APPEND generated_python ${base}_pb2.py ${base}_pb2.pyi ${base}_pb2_grpc.py)
endforeach()

# semmap.__version__ is semmapd's (setup.py writes the same file for a pip install).
file(CONFIGURE OUTPUT ${python_package}/_version.py
  CONTENT "__version__ = \"${PROJECT_VERSION}\"  # semmapd's\n")

# The generated modules import each other as `from semmap.v1 import types_pb2`.
file(CONFIGURE OUTPUT ${python_package}/v1/__init__.py
  CONTENT "\"\"\"Messages and gRPC stubs generated from proto/semmap/v1 (do not edit).\"\"\"\n")

set(package_sources
  __init__.py
  _convert.py
  aio.py
  client.py
  dataset.py
  errors.py
  types.py
  py.typed
)
set(copied_sources)
foreach(file ${package_sources})
  add_custom_command(
    OUTPUT ${python_package}/${file}
    COMMAND ${CMAKE_COMMAND} -E copy_if_different ${CMAKE_CURRENT_SOURCE_DIR}/semmap/${file}
            ${python_package}/${file}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/semmap/${file}
    COMMENT "copy semmap/${file}"
    VERBATIM)
  list(APPEND copied_sources ${python_package}/${file})
endforeach()

add_custom_target(semmap_python ALL DEPENDS ${generated_python} ${copied_sources})

if(SEMMAP_BUILD_TESTS)
  # The package against a real semmapd on loopback (tests/python).
  add_test(NAME python_client
    COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${python_root} SEMMAPD=$<TARGET_FILE:semmapd>
            PYTHONDONTWRITEBYTECODE=1
            ${SEMMAP_PYTHON3} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/tests/python
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(python_client PROPERTIES LABELS integration TIMEOUT 300)
endif()
