# server/: safetymapd, the gRPC server and its HTTP endpoint (dashboard and JSON API).
#   safetymap_server   handlers, reactors, config, logging, metrics, lifecycle (on rpc/), HTTP
#   safetymapd         the binary
#   safetymapd-testing the binary with the crash tests' fault injection (tests only, not installed)

# cpp-httplib as Debian builds it: a shared library with OpenSSL, zlib and Brotli support,
# whose pkg-config file carries the CPPHTTPLIB_*_SUPPORT definitions its ABI was built with.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)
find_package(ZLIB REQUIRED)  # gzip of large answers (server/http_body.hpp)

add_library(safetymap_server status.cpp auth.cpp field_check.cpp handlers.cpp speed_limit_session.cpp build_map_session.cpp export_samples_session.cpp admission.cpp reply_size.cpp worker_pool.cpp logging.cpp config.cpp
            server_state.cpp method_registry.cpp grpc_service.cpp call_gate.cpp daemon.cpp metrics.cpp metrics_http.cpp http_api.cpp
            http_body.cpp http_listener.cpp http_server.cpp)
target_link_libraries(safetymap_server PUBLIC safetymap_rpc safetymap_export spdlog::spdlog gRPC::grpc++
                      gRPC::grpc++_reflection absl::synchronization Threads::Threads
                      PRIVATE PkgConfig::HTTPLIB ZLIB::ZLIB)
# The dashboard's files and the chart library: found as the shipped robots are (an environment
# variable, else a path of this build).
set_source_files_properties(http_server.cpp PROPERTIES COMPILE_DEFINITIONS
  "SAFETYMAP_DEFAULT_WEB_DIR=\"${PROJECT_SOURCE_DIR}/web\";SAFETYMAP_DEFAULT_NODE_MODULES_DIR=\"${PROJECT_BINARY_DIR}/node_modules\"")
safetymap_warnings(safetymap_server)

add_executable(safetymapd main.cpp)
target_link_libraries(safetymapd PRIVATE safetymap_server)
safetymap_warnings(safetymapd)

if(SAFETYMAP_BUILD_TESTS)
  add_executable(safetymapd-testing testing_main.cpp)
  target_link_libraries(safetymapd-testing PRIVATE safetymap_server)
  safetymap_warnings(safetymapd-testing)
endif()
