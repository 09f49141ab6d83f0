# semmap-bench: the performance benchmarks (issue 7). They print figures and
# never fail on speed; bench_smoke only checks that every subcommand runs and
# reports the documented keys.

# The reference pipeline is the only code of the benchmark that includes
# PCL; it also needs PCL's surface module (ConvexHull), which the engine does not.
find_package(PCL 1.13 REQUIRED COMPONENTS common filters kdtree search sample_consensus segmentation surface)
add_library(semmap_bench_reference STATIC reference_pipeline.cpp)
target_link_libraries(semmap_bench_reference PUBLIC semmap::core PRIVATE ${PCL_LIBRARIES} semmap_warnings)
target_include_directories(semmap_bench_reference SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(semmap_bench_reference PRIVATE ${PCL_DEFINITIONS})

add_executable(semmap-bench
  main.cpp
  bench_common.cpp
  synthetic_map.cpp
  frame_bench.cpp
  ingest_bench.cpp
  fleet_bench.cpp
  query_bench.cpp
  reload_bench.cpp
  subscription_bench.cpp)
target_link_libraries(semmap-bench PRIVATE semmap_bench_reference semmap::tools semmap::client semmap::storage
  semmap_test_server_process nlohmann_json::nlohmann_json Threads::Threads semmap_warnings)
cmake_path(SET semmap_bench_default_data NORMALIZE "${PROJECT_SOURCE_DIR}/../shared/data/redkitchen")
target_compile_definitions(semmap-bench PRIVATE
  SEMMAP_BENCH_DEFAULT_DATA="${semmap_bench_default_data}"
  SEMMAP_BENCH_SEMMAPD="$<TARGET_FILE:semmapd>")
add_dependencies(semmap-bench semmapd)

add_test(NAME bench_smoke
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/bench_smoke.py $<TARGET_FILE:semmap-bench>
          ${PROJECT_SOURCE_DIR}/tests/data/redkitchen-sample)
set_tests_properties(bench_smoke PROPERTIES LABELS integration TIMEOUT 300)
