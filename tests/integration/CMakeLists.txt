# Integration tests on real data. The full data sets live in ../shared/data
# beside the checkout; the bundled sample in tests/data.
set(SEMMAP_SHARED_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH "Folder with redkitchen/ and mosd/")

# Regression floors: a little below the figures reported in the README.
set(integration_defs
  SEMMAP_SHARED_DATA_DIR="${SEMMAP_SHARED_DATA_DIR}"
  SEMMAP_SAMPLE_DIR="${PROJECT_SOURCE_DIR}/tests/data/redkitchen-sample"
  SEMMAP_REDKITCHEN_MIN_TP=15
  SEMMAP_REDKITCHEN_NOISY_MIN_TP=11
  SEMMAP_MOSD_MIN_MEAN_IOU=0.80)

add_executable(semmap_test_redkitchen test_redkitchen.cpp)
target_link_libraries(semmap_test_redkitchen PRIVATE semmap::tools GTest::gtest_main semmap_warnings)
target_compile_definitions(semmap_test_redkitchen PRIVATE ${integration_defs})
gtest_discover_tests(semmap_test_redkitchen DISCOVERY_TIMEOUT 60 PROPERTIES LABELS integration TIMEOUT 900)

add_executable(semmap_test_mosd test_mosd.cpp)
target_link_libraries(semmap_test_mosd PRIVATE semmap::core ${PCL_LIBRARIES} nlohmann_json::nlohmann_json
  GTest::gtest_main semmap_warnings)
target_include_directories(semmap_test_mosd SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(semmap_test_mosd PRIVATE ${integration_defs} ${PCL_DEFINITIONS})
gtest_discover_tests(semmap_test_mosd DISCOVERY_TIMEOUT 60 PROPERTIES LABELS integration TIMEOUT 300)

# The command-line tools as a newcomer runs them: replay the sample, then eval.
add_test(NAME semmapctl_replay_eval
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_replay_eval.sh $<TARGET_FILE:semmapctl>
          ${PROJECT_SOURCE_DIR}/tests/data/redkitchen-sample ${CMAKE_CURRENT_BINARY_DIR}/cli-out)
set_tests_properties(semmapctl_replay_eval PROPERTIES LABELS integration TIMEOUT 300)

# semmapd over gRPC: a real server process on loopback and the C++ client.
# The client side of gRPC's standard health and reflection services.
set(convention_protos ${CMAKE_CURRENT_SOURCE_DIR}/protos/grpc/health/v1/health.proto
                      ${CMAKE_CURRENT_SOURCE_DIR}/protos/grpc/reflection/v1alpha/reflection.proto)
set(convention_dir ${CMAKE_CURRENT_BINARY_DIR}/gen)
get_target_property(grpc_cpp_plugin gRPC::grpc_cpp_plugin LOCATION)
set(convention_sources)
foreach(proto ${convention_protos})
  file(RELATIVE_PATH rel ${CMAKE_CURRENT_SOURCE_DIR}/protos ${proto})
  string(REGEX REPLACE "\\.proto$" "" base ${convention_dir}/${rel})
  add_custom_command(
    OUTPUT ${base}.pb.cc ${base}.pb.h ${base}.grpc.pb.cc ${base}.grpc.pb.h
    COMMAND protobuf::protoc --proto_path=${CMAKE_CURRENT_SOURCE_DIR}/protos --cpp_out=${convention_dir}
            --grpc_out=${convention_dir} --plugin=protoc-gen-grpc=${grpc_cpp_plugin} ${proto}
    DEPENDS ${proto} protobuf::protoc VERBATIM)
  list(APPEND convention_sources ${base}.pb.cc ${base}.grpc.pb.cc)
endforeach()
file(MAKE_DIRECTORY ${convention_dir})

add_executable(semmap_test_server test_server.cpp ${convention_sources})
target_include_directories(semmap_test_server SYSTEM PRIVATE ${convention_dir})
target_link_libraries(semmap_test_server PRIVATE semmap::tools semmap::client semmap_test_support semmap_test_server_process
  GTest::gtest_main GTest::gmock semmap_warnings)
target_compile_definitions(semmap_test_server PRIVATE ${integration_defs}
  SEMMAP_SEMMAPD="$<TARGET_FILE:semmapd>"
  SEMMAP_TEST_OUTPUT_DIR="${CMAKE_CURRENT_BINARY_DIR}/server-out")
add_dependencies(semmap_test_server semmapd)
gtest_discover_tests(semmap_test_server DISCOVERY_TIMEOUT 60 PROPERTIES LABELS integration TIMEOUT 300)

# semmapd over TLS (certificates made for the run by tests/support/make_test_certs.sh).
add_executable(semmap_test_tls test_tls.cpp)
target_link_libraries(semmap_test_tls PRIVATE semmap::client semmap_test_server_process GTest::gtest_main GTest::gmock
  semmap_warnings)
target_compile_definitions(semmap_test_tls PRIVATE
  SEMMAP_SEMMAPD="$<TARGET_FILE:semmapd>"
  SEMMAP_MAKE_TEST_CERTS="${PROJECT_SOURCE_DIR}/tests/support/make_test_certs.sh"
  SEMMAP_TEST_OUTPUT_DIR="${CMAKE_CURRENT_BINARY_DIR}/tls-out")
add_dependencies(semmap_test_tls semmapd)
gtest_discover_tests(semmap_test_tls DISCOVERY_TIMEOUT 60 PROPERTIES LABELS integration TIMEOUT 120)

# semmapd and semmapctl as a user runs them.
add_test(NAME semmapctl_server
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_server.sh $<TARGET_FILE:semmapd> $<TARGET_FILE:semmapctl>
          ${PROJECT_SOURCE_DIR}/tests/data/redkitchen-sample ${CMAKE_CURRENT_BINARY_DIR}/cli-server-out)
set_tests_properties(semmapctl_server PROPERTIES LABELS integration TIMEOUT 300)

# Durable maps: restarts, SIGKILL, bad and full database files.
add_executable(semmap_test_durability test_durability.cpp)
target_link_libraries(semmap_test_durability PRIVATE semmap::tools semmap::client semmap::storage semmap_test_support
  semmap_test_postgres
  semmap_test_server_process GTest::gtest_main GTest::gmock semmap_warnings)
target_compile_definitions(semmap_test_durability PRIVATE ${integration_defs}
  SEMMAP_SEMMAPD="$<TARGET_FILE:semmapd>"
  SEMMAP_TEST_OUTPUT_DIR="${CMAKE_CURRENT_BINARY_DIR}/durability-out")
add_dependencies(semmap_test_durability semmapd)
gtest_discover_tests(semmap_test_durability DISCOVERY_TIMEOUT 60 PROPERTIES LABELS integration TIMEOUT 600)

# Two robots streaming the redkitchen halves into one map (issue: shared maps).
add_test(NAME semmapctl_two_robots
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_two_robots.sh $<TARGET_FILE:semmapd> $<TARGET_FILE:semmapctl>
          ${SEMMAP_SHARED_DATA_DIR}/redkitchen ${CMAKE_CURRENT_BINARY_DIR}/two-robots-out)
set_tests_properties(semmapctl_two_robots PROPERTIES LABELS integration TIMEOUT 900)

# Standing queries on the redkitchen frames: events equal on() / near() after every frame.
add_executable(semmap_test_subscriptions test_subscriptions.cpp)
target_link_libraries(semmap_test_subscriptions PRIVATE semmap::tools semmap::client semmap_test_server_process
  GTest::gtest_main GTest::gmock semmap_warnings)
target_compile_definitions(semmap_test_subscriptions PRIVATE ${integration_defs}
  SEMMAP_SEMMAPD="$<TARGET_FILE:semmapd>"
  SEMMAP_TEST_OUTPUT_DIR="${CMAKE_CURRENT_BINARY_DIR}/subscriptions-out")
add_dependencies(semmap_test_subscriptions semmapd)
gtest_discover_tests(semmap_test_subscriptions DISCOVERY_TIMEOUT 60 PROPERTIES LABELS integration TIMEOUT 600)

# Several semmapd on one PostgreSQL database: a writer per map, followers, takeover.
add_executable(semmap_test_fleet test_fleet.cpp)
target_link_libraries(semmap_test_fleet PRIVATE semmap::tools semmap::client semmap_test_support semmap_test_postgres
  semmap_test_server_process GTest::gtest_main GTest::gmock semmap_warnings)
target_compile_definitions(semmap_test_fleet PRIVATE ${integration_defs}
  SEMMAP_SEMMAPD="$<TARGET_FILE:semmapd>"
  SEMMAP_TEST_OUTPUT_DIR="${CMAKE_CURRENT_BINARY_DIR}/fleet-out")
add_dependencies(semmap_test_fleet semmapd)
gtest_discover_tests(semmap_test_fleet DISCOVERY_TIMEOUT 60 PROPERTIES LABELS integration TIMEOUT 600)
