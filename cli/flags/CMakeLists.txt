# cli/flags/: the command-line flag parser and the flags that the CLI and safetymap-load share
# (robot, payload, points of interest, regions). The only part of cli/ that load/ may use.
add_library(safetymap_cli_flags cli_args.cpp shared_flags.cpp)
target_link_libraries(safetymap_cli_flags PUBLIC safetymap_engine safetymap_mesh)
safetymap_warnings(safetymap_cli_flags)
