# Every bench/*_bench.cpp becomes one Google Benchmark executable (not run by ctest).
pkg_check_modules(OROCOS_KDL_BENCH REQUIRED IMPORTED_TARGET orocos-kdl)
find_library(KDL_PARSER_LIBRARY_BENCH kdl_parser REQUIRED)
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
# store_bench runs the real binaries and the tests' PostgreSQL cluster and server harness.
find_package(GTest QUIET)
foreach(source IN LISTS sources)
  get_filename_component(name ${source} NAME_WE)
  if(name STREQUAL "store_bench" AND
     NOT (GTest_FOUND AND TARGET safetymapd AND TARGET safetymap-load))
    message(STATUS "store_bench: not built (needs GoogleTest, safetymapd and safetymap-load)")
    continue()
  endif()
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE safetymap_core benchmark::benchmark PkgConfig::OROCOS_KDL_BENCH
    ${KDL_PARSER_LIBRARY_BENCH} PkgConfig::URDFDOM NLopt::nlopt)
  target_compile_definitions(${name} PRIVATE SAFETYMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  safetymap_warnings(${name})
endforeach()
# QueryPoint's handler without gRPC needs the server library.
target_link_libraries(query_bench PRIVATE safetymap_server)
# PostgreSQL against SQLite and replicas (docs/benchmarks.md): starts PostgreSQL, safetymapd,
# safetymap and safetymap-load of this build.
if(TARGET store_bench)
  target_link_libraries(store_bench PRIVATE safetymap_server safetymap_load GTest::gtest)
  target_compile_definitions(store_bench PRIVATE SAFETYMAP_BINARY_DIR="${PROJECT_BINARY_DIR}")
  add_dependencies(store_bench safetymapd safetymap safetymap-load)
endif()
# The time-optimal timing is in the engine; it runs under the daemon's allocator settings.
target_link_libraries(time_optimal_bench PRIVATE safetymap_engine safetymap_server_ops)
# The whole arm's speed limit per state is in the engine.
target_link_libraries(whole_arm_bench PRIVATE safetymap_engine)
