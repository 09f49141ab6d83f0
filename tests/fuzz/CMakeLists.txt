# libFuzzer targets, one per untrusted input semmapd decodes (configured only
# with SEMMAP_FUZZ=ON and clang; tests/fuzz/run.sh builds and runs them).
# `cmake --build build-fuzz --target fuzz` builds the fuzzers and the
# libraries they link, nothing else.
add_custom_target(fuzz)

function(semmap_fuzzer name)
  add_executable(semmap_fuzz_${name} fuzz_${name}.cpp)
  target_link_libraries(semmap_fuzz_${name} PRIVATE ${ARGN} semmap_warnings)
  target_link_options(semmap_fuzz_${name} PRIVATE -fsanitize=fuzzer)
  add_dependencies(fuzz semmap_fuzz_${name})
endfunction()

# semmapd's request handling without its transports: the gRPC services and
# the socket code (the slowest files to build) are not what is fuzzed.
get_target_property(server_sources semmap_server SOURCES)
get_target_property(server_libraries semmap_server LINK_LIBRARIES)
list(FILTER server_sources EXCLUDE REGEX "(^|/)(services|grpc_server|http_server|semmap_server)\\.cpp$")
list(TRANSFORM server_sources PREPEND ${PROJECT_SOURCE_DIR}/server/ REGEX "^[^/]")
add_library(semmap_fuzz_server STATIC ${server_sources})
target_include_directories(semmap_fuzz_server PUBLIC ${PROJECT_SOURCE_DIR}/server ${PROJECT_BINARY_DIR}/server/generated)
target_link_libraries(semmap_fuzz_server PUBLIC ${server_libraries})

# An IngestRequest as it arrives on the ingest stream: map name, then the
# frame's decoding (raw / float / PNG depth, cloud, masks) and validateFrame().
semmap_fuzzer(frame semmap_fuzz_server)

# A depth PNG as robots send it and the dataset reader loads it.
semmap_fuzzer(png_depth semmap::storage)

# The query string of the HTTP API's GET forms: the routes, then the request
# messages to the engine's ObjectFilter and queries.
semmap_fuzzer(http_query semmap_fuzz_server)

# A config file plus flags.
semmap_fuzzer(config semmap_server_config)
