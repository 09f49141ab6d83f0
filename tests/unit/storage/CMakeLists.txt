add_executable(semmap_test_map_store test_map_store.cpp)
target_link_libraries(semmap_test_map_store PRIVATE semmap::storage semmap_test_postgres GTest::gtest_main GTest::gmock semmap_warnings)
target_compile_definitions(semmap_test_map_store PRIVATE SEMMAP_STORAGE_FIXTURES="${CMAKE_CURRENT_SOURCE_DIR}/fixtures")
gtest_discover_tests(semmap_test_map_store DISCOVERY_TIMEOUT 60)

add_executable(semmap_test_png_depth test_png_depth.cpp)
target_link_libraries(semmap_test_png_depth PRIVATE semmap::storage PNG::PNG GTest::gtest_main GTest::gmock
                                                    semmap_warnings)
gtest_discover_tests(semmap_test_png_depth DISCOVERY_TIMEOUT 60)

add_executable(semmap_test_georeference test_georeference.cpp)
target_link_libraries(semmap_test_georeference PRIVATE semmap::storage GTest::gtest_main GTest::gmock semmap_warnings)
gtest_discover_tests(semmap_test_georeference DISCOVERY_TIMEOUT 60)
