# Map formats and persistence: GeoJSON export/import, PNG depth, and the
# map store on SQLite or PostgreSQL. Depends on core only; never on gRPC.
add_library(semmap_storage
  src/geojson.cpp
  src/georeference.cpp
  src/png_depth.cpp
  src/sql.cpp
  src/sqlite.cpp
  src/postgres.cpp
  src/schema.cpp
  src/object_codec.cpp
  src/map_store.cpp
  src/map_leases.cpp
  src/postgis.cpp
  src/commit_listener.cpp
)
add_library(semmap::storage ALIAS semmap_storage)
target_include_directories(semmap_storage PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(semmap_storage
  PUBLIC semmap::core nlohmann_json::nlohmann_json
  PRIVATE PNG::PNG SQLite::SQLite3 PostgreSQL::PostgreSQL PROJ::proj semmap_warnings)
