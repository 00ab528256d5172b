# export/: CSV, JSON and SVG exports of Safety Maps and payload queries (docs/exports.md).
add_library(safetymap_export csv_json.cpp svg_safety_map.cpp svg_grid.cpp svg_trajectory.cpp svg_time_optimal.cpp
  svg_util.cpp)
target_link_libraries(safetymap_export PUBLIC safetymap_core)
safetymap_warnings(safetymap_export)
