# engine/: the use cases shared by the server and the CLI's local commands (no gRPC, no I/O
# beyond storage).
add_library(safetymap_engine query.cpp robot_source.cpp json_value.cpp service.cpp
  stored_refinement.cpp)
target_link_libraries(safetymap_engine PUBLIC safetymap_core safetymap_storage)
safetymap_warnings(safetymap_engine)
target_compile_definitions(safetymap_engine PUBLIC SAFETYMAP_DEFAULT_ROBOTS_DIR="${PROJECT_SOURCE_DIR}/robots")
