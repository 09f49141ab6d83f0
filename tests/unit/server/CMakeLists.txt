foreach(name config flags)
  add_executable(semmap_test_${name} test_${name}.cpp)
  target_link_libraries(semmap_test_${name} PRIVATE semmap_server_config GTest::gtest_main GTest::gmock semmap_warnings)
  gtest_discover_tests(semmap_test_${name} DISCOVERY_TIMEOUT 60)
endforeach()

foreach(name event_log live_map auth http_routes prepare_pool)
  add_executable(semmap_test_${name} test_${name}.cpp)
  target_link_libraries(semmap_test_${name} PRIVATE semmap_server semmap_test_support semmap_test_fault_vfs GTest::gtest_main GTest::gmock
                                                    semmap_warnings)
  gtest_discover_tests(semmap_test_${name} DISCOVERY_TIMEOUT 60)
endforeach()
