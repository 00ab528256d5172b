# engine/: the use cases shared by the server and the CLI's local commands (no gRPC, no I/O
# beyond storage).
add_library(safetymap_engine query.cpp trajectory.cpp whole_arm.cpp time_optimal.cpp robot_source.cpp map_params_json.cpp
  names.cpp service.cpp stored_refinement.cpp map_view.cpp)
target_link_libraries(safetymap_engine PUBLIC safetymap_core safetymap_storage PRIVATE spdlog::spdlog)
safetymap_warnings(safetymap_engine)
# Only robot_source.cpp needs the path (kept off other files so their compiles cache across trees).
set_source_files_properties(robot_source.cpp PROPERTIES
  COMPILE_DEFINITIONS SAFETYMAP_DEFAULT_ROBOTS_DIR="${PROJECT_SOURCE_DIR}/robots")
