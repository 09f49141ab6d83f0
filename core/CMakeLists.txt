# semmap::core - the mapping engine. Pure library: PCL, Eigen, Boost.Geometry.
# PCL stays PRIVATE: no public header includes it.
add_library(semmap_core
  src/status.cpp
  src/frame.cpp
  src/geometry2d.cpp
  src/preprocess.cpp
  src/segmentation.cpp
  src/assignment.cpp
  src/shapes.cpp
  src/label_policy.cpp
  src/likelihood.cpp
  src/visibility.cpp
  src/object_map.cpp
  src/refinement.cpp
  src/cloud_filters.cpp
  src/point_grid.cpp
  src/evidence.cpp
  src/support_planes.cpp
  src/wall_memory.cpp
  src/mapper.cpp
  src/queries.cpp
  src/standing_query.cpp
)
add_library(semmap::core ALIAS semmap_core)
target_include_directories(semmap_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(semmap_core
  PUBLIC Eigen3::Eigen Boost::headers
  PRIVATE ${PCL_LIBRARIES} semmap_warnings)
target_include_directories(semmap_core SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(semmap_core PRIVATE ${PCL_DEFINITIONS})
# The engine never reads errno after a math call: without it, std::sqrt is
# one instruction that loops can vectorize (outlier removal's distances).
target_compile_options(semmap_core PRIVATE -fno-math-errno)
