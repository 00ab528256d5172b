cmake_minimum_required(VERSION 3.25)
project(safetymap VERSION 0.1.0 LANGUAGES CXX C)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

# Instruction set for everything built here (one ISA for all code, so no inline function is
# compiled twice for different CPUs): x86-64-v2 (SSE4.2 and POPCNT, every x86-64 CPU since 2011)
# by default. Its blend instructions make the velocity closed forms' compare-and-select steps one
# instruction each (8-19 % per solve, bench/velocity_bench). Without FMA every result is bit for
# bit that of baseline x86-64. Set SAFETYMAP_MARCH empty for the compiler's default.
set(SAFETYMAP_MARCH "x86-64-v2" CACHE STRING "-march for project code (empty: compiler default)")
if(SAFETYMAP_MARCH AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  add_compile_options(-march=${SAFETYMAP_MARCH})
endif()

option(SAFETYMAP_BUILD_TESTS "Build the test suite" ON)
option(SAFETYMAP_BUILD_BENCH "Build the benchmarks" ON)
include(cmake/sanitizers.cmake)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(PkgConfig REQUIRED)
pkg_check_modules(URDFDOM REQUIRED IMPORTED_TARGET urdfdom)
find_package(NLopt REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(Threads REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)

# Warnings as errors for project code only (dependencies are included as SYSTEM).
function(safetymap_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Werror)
endfunction()

add_subdirectory(util)
add_subdirectory(core)
add_subdirectory(storage)
add_subdirectory(engine)
foreach(module proto rpc server)
  if(EXISTS ${PROJECT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
option(SAFETYMAP_BUILD_EXPORT "Build the export library (CSV, JSON, SVG)" ON)
if(SAFETYMAP_BUILD_EXPORT)
  add_subdirectory(export)
endif()
add_subdirectory(client)  # the client libraries (C++, Python)
add_subdirectory(cli)     # the safetymap CLI
if(TARGET safetymap_proto)
  add_subdirectory(load)  # safetymap-load, the load generator
endif()
include(cmake/install.cmake)  # the installed package: SafetyMap::core, SafetyMap::client

if(SAFETYMAP_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
  # Static checks of deploy/ (Dockerfile, compose, Kubernetes, systemd) against the build; they
  # check the release packaging, so a sanitizer build (other runtime libraries) skips them.
  if(NOT SAFETYMAP_SANITIZE)
    add_subdirectory(tests/deploy)
  endif()
endif()
if(SAFETYMAP_FUZZ)
  add_subdirectory(fuzz)
endif()
if(SAFETYMAP_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
