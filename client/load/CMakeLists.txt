# client/load/: safetymap-load, the load generator (built next to the safetymap CLI).
add_library(safetymap_load latency_histogram.cpp load_options.cpp workloads.cpp cpu_usage.cpp
            load_runner.cpp load_report.cpp speed_limit_stream.cpp)
target_link_libraries(safetymap_load PUBLIC safetymap_cli safetymap_rpc gRPC::grpc++ absl::synchronization Threads::Threads)
safetymap_warnings(safetymap_load)

add_executable(safetymap-load main.cpp)
target_link_libraries(safetymap-load PRIVATE safetymap_load)
set_target_properties(safetymap-load PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/client)
safetymap_warnings(safetymap-load)
