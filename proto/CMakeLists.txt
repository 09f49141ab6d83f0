# The public API: C++ messages and gRPC stubs generated from proto/semmap/v1.
set(semmap_protos
  ${CMAKE_CURRENT_SOURCE_DIR}/semmap/v1/types.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/semmap/v1/ingest.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/semmap/v1/query.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/semmap/v1/maps.proto
)
set(generated_dir ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${generated_dir})
get_target_property(grpc_cpp_plugin gRPC::grpc_cpp_plugin LOCATION)

set(generated_sources)
foreach(proto ${semmap_protos})
  get_filename_component(name ${proto} NAME_WE)
  set(base ${generated_dir}/semmap/v1/${name})
  add_custom_command(
    OUTPUT ${base}.pb.cc ${base}.pb.h ${base}.grpc.pb.cc ${base}.grpc.pb.h
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --cpp_out=${generated_dir}
      --grpc_out=${generated_dir}
      --plugin=protoc-gen-grpc=${grpc_cpp_plugin}
      ${proto}
    DEPENDS ${proto} protobuf::protoc
    COMMENT "protoc ${name}.proto"
    VERBATIM)
  list(APPEND generated_sources ${base}.pb.cc ${base}.grpc.pb.cc)
endforeach()

add_library(semmap_proto ${generated_sources})
add_library(semmap::proto ALIAS semmap_proto)
# Generated code is a system include: its warnings are not ours.
target_include_directories(semmap_proto SYSTEM PUBLIC ${generated_dir})
target_link_libraries(semmap_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)

# Text forms of API messages shared by the HTTP API and semmapctl.
add_library(semmap_proto_text text/region_text.cpp)
add_library(semmap::proto_text ALIAS semmap_proto_text)
target_include_directories(semmap_proto_text PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/text)
target_link_libraries(semmap_proto_text PUBLIC semmap_proto semmap::core PRIVATE semmap_warnings)
