# cli/: the safetymap CLI (local commands on the engine, remote commands over gRPC).
add_subdirectory(flags)

add_library(safetymap_cli result_json.cpp text_table.cpp progress_bar.cpp query_output.cpp
  robot_output.cpp table_output.cpp link_shapes_output.cpp trajectory_command.cpp
  map_view_output.cpp local_commands.cpp regions_output.cpp payload_output.cpp)
target_link_libraries(safetymap_cli PUBLIC safetymap_cli_flags safetymap_engine safetymap_export
                      safetymap_rpc)
safetymap_warnings(safetymap_cli)

# Remote commands: gRPC calls to safetymapd (the wire layer rpc/ is shared with the server).
add_library(safetymap_cli_remote remote_commands.cpp grpc_channel.cpp)
target_link_libraries(safetymap_cli_remote PUBLIC safetymap_cli safetymap_rpc safetymap_client
                      gRPC::grpc++)
safetymap_warnings(safetymap_cli_remote)

add_executable(safetymap main.cpp commands.cpp)
target_link_libraries(safetymap PRIVATE safetymap_cli safetymap_cli_remote)
safetymap_warnings(safetymap)
