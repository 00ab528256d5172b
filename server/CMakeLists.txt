# server/: safetymapd, the gRPC server and its HTTP endpoints (dashboard and JSON API, /metrics),
# one static library per file group (docs/architecture.md, section 2, "Inside server/"):
#   safetymap_server_ops      operations every group uses: config and flags, logging, metrics
#   safetymap_server_neutral  transport-neutral: handlers, sessions, admission, reply size,
#                             status, tokens, the method registry, the state every call shares
#   safetymap_server_grpc     the gRPC reactors
#   safetymap_server_http     the HTTP endpoint, the JSON API and the bounded connection loop
#   safetymap_server          operations that start both transports: the daemon, /metrics
#   safetymapd                the binary
#   safetymapd-testing        the binary with the crash tests' fault injection (tests only, not installed)

# cpp-httplib as Debian builds it: a shared library with OpenSSL, zlib and Brotli support,
# whose pkg-config file carries the CPPHTTPLIB_*_SUPPORT definitions its ABI was built with.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)
find_package(ZLIB REQUIRED)  # gzip of large answers (server/http_body.hpp)

# The metrics' method series and the flags' --db check come from rpc/ and storage/ (through
# safetymap_rpc); logging.hpp's callers see spdlog.
add_library(safetymap_server_ops config.cpp logging.cpp metrics.cpp malloc_retention.cpp)
target_link_libraries(safetymap_server_ops PUBLIC safetymap_rpc spdlog::spdlog Threads::Threads)
safetymap_warnings(safetymap_server_ops)

# No transport: grpc::Status (a value type of grpc++) is the status of every call, and the
# messages come from safetymap_proto; both reach it through safetymap_rpc. ServerState holds the
# metrics, hence the operations below it.
add_library(safetymap_server_neutral status.cpp auth.cpp field_check.cpp handlers.cpp
            speed_limit_session.cpp build_map_session.cpp export_samples_session.cpp
            admission.cpp reply_size.cpp worker_pool.cpp server_state.cpp method_registry.cpp
            call_gate.cpp)
target_link_libraries(safetymap_server_neutral PUBLIC safetymap_server_ops safetymap_rpc
                      Threads::Threads PRIVATE safetymap_export)
safetymap_warnings(safetymap_server_neutral)

add_library(safetymap_server_grpc grpc_service.cpp)
target_link_libraries(safetymap_server_grpc PUBLIC safetymap_server_neutral gRPC::grpc++)
safetymap_warnings(safetymap_server_grpc)

# The connection loop uses OpenSSL itself (the TLS handshake and records on its own sockets).
add_library(safetymap_server_http http_api.cpp http_body.cpp http_listener.cpp http_server.cpp)
target_link_libraries(safetymap_server_http PUBLIC safetymap_server_neutral
                      PRIVATE PkgConfig::HTTPLIB ZLIB::ZLIB OpenSSL::SSL)
# The dashboard's files and the chart library: found as the shipped robots are (an environment
# variable, else a path of this build).
set_source_files_properties(http_server.cpp PROPERTIES COMPILE_DEFINITIONS
  "SAFETYMAP_DEFAULT_WEB_DIR=\"${PROJECT_SOURCE_DIR}/web\";SAFETYMAP_DEFAULT_NODE_MODULES_DIR=\"${PROJECT_BINARY_DIR}/node_modules\"")
safetymap_warnings(safetymap_server_http)

# Start and shutdown: both transports, gRPC reflection and health, the Prometheus listener.
add_library(safetymap_server daemon.cpp metrics_http.cpp)
target_link_libraries(safetymap_server PUBLIC safetymap_server_grpc safetymap_server_http
                      PRIVATE gRPC::grpc++_reflection PkgConfig::HTTPLIB)
safetymap_warnings(safetymap_server)

add_executable(safetymapd main.cpp)
target_link_libraries(safetymapd PRIVATE safetymap_server)
safetymap_warnings(safetymapd)

if(SAFETYMAP_BUILD_TESTS)
  add_executable(safetymapd-testing testing_main.cpp)
  target_link_libraries(safetymapd-testing PRIVATE safetymap_server)
  safetymap_warnings(safetymapd-testing)
endif()
