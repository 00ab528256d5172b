# Every bench/*_bench.cpp becomes one Google Benchmark executable (not run by ctest).
pkg_check_modules(OROCOS_KDL_BENCH REQUIRED IMPORTED_TARGET orocos-kdl)
find_library(KDL_PARSER_LIBRARY_BENCH kdl_parser REQUIRED)
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
foreach(source IN LISTS sources)
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE safetymap_core benchmark::benchmark PkgConfig::OROCOS_KDL_BENCH
    ${KDL_PARSER_LIBRARY_BENCH} PkgConfig::URDFDOM NLopt::nlopt)
  target_compile_definitions(${name} PRIVATE SAFETYMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  safetymap_warnings(${name})
endforeach()
# QueryPoint's handler without gRPC needs the server library.
target_link_libraries(query_bench PRIVATE safetymap_server)
