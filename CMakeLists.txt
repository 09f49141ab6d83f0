cmake_minimum_required(VERSION 3.25)
# C is enabled as well as C++: PCL's VTK config needs MPI's C target at generate time.
project(semmap VERSION 0.1.0 LANGUAGES C CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

option(SEMMAP_BUILD_TESTS "Build the test suite" ON)
option(SEMMAP_SANITIZE "Build everything with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
if(SEMMAP_SANITIZE)
  # Any finding stops the program (and fails its test) instead of scrolling past.
  # -O1 (after the build type's -O3) as the sanitizers' docs advise and line
  # tables only (-g1): stack traces keep file:line, and the PCL-heavy files
  # compile in a fraction of the time.
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g1 -O1)
  # Eigen picks its aligned allocator by __SANITIZE_ADDRESS__: under ASan it
  # stores an offset before each block, without it (as Debian built PCL) it
  # relies on malloc's 16-byte alignment. Vectors PCL allocates and we free
  # (RANSAC's coefficients) must use one scheme on both sides: PCL's.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
  add_link_options(-fsanitize=address,undefined)
endif()
# libFuzzer targets (tests/fuzz, run by tests/fuzz/run.sh in build-fuzz/): every
# library is instrumented for coverage and checked by ASan + UBSan, so that the
# fuzzers steer by and stop at what happens inside semmap's own code. Only the
# `fuzz` target (the fuzzers and the libraries they link) is meant to be built
# in such a tree.
option(SEMMAP_FUZZ "Build the libFuzzer targets of tests/fuzz (needs clang)" OFF)
if(SEMMAP_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "SEMMAP_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++-14 "
                        "-DCMAKE_C_COMPILER=clang-14, as tests/fuzz/run.sh does")
  endif()
  if(SEMMAP_SANITIZE)
    message(FATAL_ERROR "SEMMAP_FUZZ already builds with ASan + UBSan; leave SEMMAP_SANITIZE off")
  endif()
  # -O1 and assertions on (no NDEBUG): Eigen's and the standard library's
  # checks are findings too. UB stops the input instead of scrolling past.
  # Line tables are enough for the stack traces and build faster than -g.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer -gline-tables-only -O1)
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)  # as PCL was built: see SEMMAP_SANITIZE
  add_link_options(-fsanitize=address,undefined)
endif()

# Warnings for our own targets only (third-party headers are SYSTEM includes).
add_library(semmap_warnings INTERFACE)
target_compile_options(semmap_warnings INTERFACE -Wall -Wextra -Wpedantic)
# Clang checks the locking that semmap/core/mutex.h annotates (the fuzz build
# in tests/run is clang's).
if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  target_compile_options(semmap_warnings INTERFACE -Wthread-safety -Werror=thread-safety)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Boost 1.74 REQUIRED COMPONENTS program_options)
find_package(PCL 1.13 REQUIRED COMPONENTS common filters kdtree search sample_consensus segmentation io)
find_package(nlohmann_json 3 REQUIRED)
find_package(PNG REQUIRED)
find_package(SQLite3 3.40 REQUIRED)
find_package(PostgreSQL 15 REQUIRED)  # libpq: maps in a PostgreSQL database (--db postgresql://...)
find_package(PROJ 9 CONFIG REQUIRED)  # the WGS84 export of georeferenced maps
find_package(Threads REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(spdlog REQUIRED)
find_package(tomlplusplus REQUIRED)

# Before the subdirectories: tests are registered next to what they test
# (e.g. clients/python), and CTest only sees those of directories processed
# after enable_testing().
if(SEMMAP_BUILD_TESTS)
  enable_testing()
endif()

add_subdirectory(core)
add_subdirectory(storage)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(clients)

if(SEMMAP_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(SEMMAP_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
