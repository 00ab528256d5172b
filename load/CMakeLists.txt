# load/: safetymap-load, the load generator (docs/load.md). It shares the CLI's flag parser
# (cli/flags) and nothing else of cli/.
add_library(safetymap_load latency_histogram.cpp load_options.cpp workloads.cpp cpu_usage.cpp
            load_runner.cpp load_report.cpp speed_limit_stream.cpp)
target_link_libraries(safetymap_load PUBLIC safetymap_cli_flags safetymap_rpc gRPC::grpc++
                      absl::synchronization Threads::Threads)
safetymap_warnings(safetymap_load)

add_executable(safetymap-load main.cpp)
target_link_libraries(safetymap-load PRIVATE safetymap_load)
safetymap_warnings(safetymap-load)
