# server/: safetymapd, the gRPC server.
#   safetymap_server   handlers, reactors, config, logging, metrics, lifecycle (on rpc/)
#   safetymapd         the binary

add_library(safetymap_server status.cpp auth.cpp field_check.cpp handlers.cpp admission.cpp reply_size.cpp worker_pool.cpp logging.cpp config.cpp
            grpc_service.cpp daemon.cpp metrics.cpp metrics_http.cpp)
target_link_libraries(safetymap_server PUBLIC safetymap_rpc safetymap_export spdlog::spdlog gRPC::grpc++
                      gRPC::grpc++_reflection absl::synchronization Threads::Threads)
safetymap_warnings(safetymap_server)

add_executable(safetymapd main.cpp)
target_link_libraries(safetymapd PRIVATE safetymap_server)
safetymap_warnings(safetymapd)
