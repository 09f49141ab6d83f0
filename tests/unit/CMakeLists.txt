# One executable per test file: tests/unit/<module>/test_<stage>.cpp -> semmap_test_<stage>.
function(semmap_unit_test name source)
  add_executable(semmap_test_${name} ${source})
  target_link_libraries(semmap_test_${name} PRIVATE semmap::core semmap_test_support GTest::gtest_main GTest::gmock
                                                    semmap_warnings)
  gtest_discover_tests(semmap_test_${name} DISCOVERY_TIMEOUT 60)
endfunction()

semmap_unit_test(frame core/test_frame.cpp)
semmap_unit_test(geometry2d core/test_geometry2d.cpp)
semmap_unit_test(likelihood core/test_likelihood.cpp)
semmap_unit_test(label_policy core/test_label_policy.cpp)
semmap_unit_test(preprocess_segmentation core/test_preprocess_segmentation.cpp)
semmap_unit_test(assignment_shapes core/test_assignment_shapes.cpp)
semmap_unit_test(mapper core/test_mapper.cpp)
semmap_unit_test(queries core/test_queries.cpp)
semmap_unit_test(standing_query core/test_standing_query.cpp)
semmap_unit_test(query_index core/test_query_index.cpp)
semmap_unit_test(evidence_refinement core/test_evidence_refinement.cpp)
semmap_unit_test(wall_memory core/test_wall_memory.cpp)

# The hash-grid components against the PCL components they replace: the only
# unit test that links PCL and sees core's private headers.
semmap_unit_test(point_grid core/test_point_grid.cpp)
target_include_directories(semmap_test_point_grid PRIVATE ${PROJECT_SOURCE_DIR}/core/src)
target_include_directories(semmap_test_point_grid SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_link_libraries(semmap_test_point_grid PRIVATE ${PCL_LIBRARIES})
target_compile_definitions(semmap_test_point_grid PRIVATE ${PCL_DEFINITIONS})
