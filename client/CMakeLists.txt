# client/: the safetymap CLI.
add_library(safetymap_cli cli_args.cpp shared_flags.cpp result_json.cpp text_table.cpp progress_bar.cpp
  query_output.cpp robot_output.cpp table_output.cpp link_shapes_output.cpp trajectory_command.cpp map_view_output.cpp
  local_commands.cpp regions_output.cpp payload_output.cpp)
target_link_libraries(safetymap_cli PUBLIC safetymap_engine safetymap_export safetymap_rpc safetymap_mesh)
safetymap_warnings(safetymap_cli)

# The C++ client library (safetymap::Client over the generated stubs; installed as
# SafetyMap::client, docs/clients.md). Only the generated proto code and gRPC below it.
add_library(safetymap_client library/client.cpp)
target_include_directories(safetymap_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(safetymap_client PUBLIC safetymap_proto gRPC::grpc++)
safetymap_warnings(safetymap_client)

# Remote commands: gRPC calls to safetymapd (the wire layer rpc/ is shared with the server).
add_library(safetymap_cli_remote remote_commands.cpp grpc_channel.cpp)
target_link_libraries(safetymap_cli_remote PUBLIC safetymap_cli safetymap_rpc safetymap_client
                      gRPC::grpc++)
safetymap_warnings(safetymap_cli_remote)

add_executable(safetymap main.cpp)
target_link_libraries(safetymap PRIVATE safetymap_cli safetymap_cli_remote)
safetymap_warnings(safetymap)

# safetymap-load, the load generator (needs the generated gRPC code).
if(TARGET safetymap_proto)
  add_subdirectory(load)
endif()

# The Python package (client/python, docs/clients.md) importable from the build tree: its modules
# beside the stubs that proto/ generates, so PYTHONPATH=${SAFETYMAP_PYTHON_STUBS_DIR} gives
# `import safetymap` as `pip install ./client/python` does.
file(GLOB python_modules CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/src/safetymap/*.py)
set(python_copies)
foreach(module IN LISTS python_modules)
  get_filename_component(name ${module} NAME)
  set(copy ${SAFETYMAP_PYTHON_STUBS_DIR}/safetymap/${name})
  add_custom_command(OUTPUT ${copy} COMMAND ${CMAKE_COMMAND} -E copy ${module} ${copy}
                     DEPENDS ${module} COMMENT "Python package: ${name}")
  list(APPEND python_copies ${copy})
endforeach()
add_custom_target(safetymap_python_package ALL DEPENDS ${python_copies})
add_dependencies(safetymap_python_package safetymap_python_stubs)
