# semmapd. config: defaults + TOML file + flags (no gRPC here, unit-tested on its own).
add_library(semmap_server_config config.cpp flags.cpp utf8.cpp)
target_include_directories(semmap_server_config PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(semmap_server_config
  PUBLIC semmap::core
  PRIVATE semmap::storage tomlplusplus::tomlplusplus Boost::program_options semmap_warnings)

# The dashboard (clients/web), built into semmapd so that it serves it with no
# files beside the binary.
set(web_root ${PROJECT_SOURCE_DIR}/clients/web)
file(GLOB_RECURSE web_files CONFIGURE_DEPENDS ${web_root}/*)
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/generated/web_assets.cpp
  COMMAND ${CMAKE_COMMAND} -DROOT=${web_root} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/generated/web_assets.cpp
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
  DEPENDS ${web_files} ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
  COMMENT "embed clients/web into semmapd"
  VERBATIM)

configure_file(version.h.in ${CMAKE_CURRENT_BINARY_DIR}/generated/version.h @ONLY)

find_package(OpenSSL REQUIRED)  # TLS of the HTTP API (Boost.Asio's ssl) and checking certificate files

# The engine adapters (maps, events, conversion, services), without main().
add_library(semmap_server
  event_log.cpp
  live_map.cpp
  live_map_follow.cpp
  prepare_pool.cpp
  map_registry.cpp
  map_registry_fleet.cpp
  forwarder.cpp
  convert.cpp
  auth.cpp
  map_api.cpp
  metrics.cpp
  services.cpp
  grpc_server.cpp
  http_routes.cpp
  http_server.cpp
  tls.cpp
  semmap_server.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/generated/web_assets.cpp
)
add_library(semmap::server ALIAS semmap_server)
target_include_directories(semmap_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(semmap_server
  PUBLIC semmap::core semmap::storage semmap::proto semmap::proto_text semmap_server_config spdlog::spdlog
  PRIVATE gRPC::grpc++_reflection Boost::boost OpenSSL::SSL OpenSSL::Crypto Threads::Threads semmap_warnings)

add_executable(semmapd main.cpp)
target_link_libraries(semmapd PRIVATE semmap_server absl::synchronization semmap_warnings)
