# Synthetic scenes with known objects, shared by the unit tests.
add_library(semmap_test_support STATIC synthetic_scene.cpp)
target_include_directories(semmap_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(semmap_test_support PUBLIC semmap::core PRIVATE semmap_warnings)

# A fault-injecting SQLite VFS for the storage-fault tests (never in semmapd).
add_library(semmap_test_fault_vfs STATIC fault_vfs.cpp)
target_include_directories(semmap_test_fault_vfs PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(semmap_test_fault_vfs PUBLIC SQLite::SQLite3 PRIVATE semmap_warnings)

# A real semmapd child process on a free loopback port.
add_library(semmap_test_server_process STATIC server_process.cpp)
target_include_directories(semmap_test_server_process PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(semmap_test_server_process PUBLIC semmap::core PRIVATE semmap_warnings)

# Fresh store locations in the test PostgreSQL database (SEMMAP_TEST_POSTGRES).
add_library(semmap_test_postgres STATIC postgres_location.cpp)
target_include_directories(semmap_test_postgres PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(semmap_test_postgres PUBLIC semmap::storage PRIVATE semmap_warnings)
