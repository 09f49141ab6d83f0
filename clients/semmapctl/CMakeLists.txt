# Tools shared by semmapctl and the tests: dataset reading, GeoJSON, eval, replay.
add_library(semmap_tools
  dataset.cpp
  eval.cpp
  replay.cpp
  noise.cpp
  cli_args.cpp
  remote_replay.cpp
  remote_commands.cpp
)
add_library(semmap::tools ALIAS semmap_tools)
target_include_directories(semmap_tools PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(semmap_tools
  PUBLIC semmap::core semmap::storage semmap::client nlohmann_json::nlohmann_json
  PRIVATE semmap::proto_text semmap_server_config semmap_warnings)  # server/flags.h: the flags parser semmapd uses

add_executable(semmapctl main.cpp)
target_link_libraries(semmapctl PRIVATE semmap_tools semmap_server_config semmap_warnings)
