# Every tests/<module>/*_test.cpp becomes one GoogleTest executable registered with ctest.
include(GoogleTest)
pkg_check_modules(OROCOS_KDL REQUIRED IMPORTED_TARGET orocos-kdl)
find_library(KDL_PARSER_LIBRARY kdl_parser REQUIRED)

# Reference libraries used only by tests: KDL (independent dynamics) and NLopt (independent LPs).
add_library(safetymap_test_support INTERFACE)
target_link_libraries(safetymap_test_support INTERFACE GTest::gtest GTest::gmock GTest::gtest_main
  PkgConfig::OROCOS_KDL ${KDL_PARSER_LIBRARY} PkgConfig::URDFDOM NLopt::nlopt Threads::Threads)
target_compile_definitions(safetymap_test_support INTERFACE
  SAFETYMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}" SAFETYMAP_BINARY_DIR="${PROJECT_BINARY_DIR}")

function(safetymap_test_dir dir)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/*_test.cpp)
  foreach(source IN LISTS sources)
    get_filename_component(name ${source} NAME_WE)
    # The allocation-counting tests replace malloc and operator new, which a sanitizer owns.
    if(SAFETYMAP_SANITIZE AND name MATCHES "alloc")
      message(STATUS "${name}: not built under SAFETYMAP_SANITIZE (it replaces the allocator)")
      continue()
    endif()
    add_executable(${name} ${source})
    target_link_libraries(${name} PRIVATE ${ARGN} safetymap_test_support)
    safetymap_warnings(${name})
    # Line tables only (-g1): failures and sanitizer reports keep their file:line, and a test
    # object compiles about a third faster than with full debug info (docs/ci.md).
    target_compile_options(${name} PRIVATE $<$<CONFIG:RelWithDebInfo>:-g1>)
    if(dir STREQUAL "client")
      add_dependencies(${name} safetymap)
    endif()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 600)
  endforeach()
endfunction()

safetymap_test_dir(core safetymap_core safetymap_mesh)
safetymap_test_dir(client safetymap_cli)
safetymap_test_dir(engine safetymap_engine)
if(TARGET time_optimal_reference_test)
  add_dependencies(time_optimal_reference_test safetymap)  # it runs the CLI too
endif()
if(TARGET safetymap_export)
  safetymap_test_dir(export safetymap_export)
endif()
if(TARGET safetymap_storage)
  safetymap_test_dir(storage safetymap_storage)
endif()
if(TARGET safetymap_rpc)
  safetymap_test_dir(rpc safetymap_rpc)
endif()
if(TARGET safetymapd)
  # Integration tests against the real safetymapd and safetymap binaries.
  safetymap_test_dir(server safetymap_rpc)
  file(GLOB server_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/server/*_test.cpp)
  foreach(source IN LISTS server_tests)
    get_filename_component(name ${source} NAME_WE)
    add_dependencies(${name} safetymapd safetymapd-testing safetymap safetymap_python_package)
    target_compile_definitions(${name} PRIVATE SAFETYMAP_PYTHON_STUBS_DIR="${SAFETYMAP_PYTHON_STUBS_DIR}")
  endforeach()
  if(TARGET client_library_test)
    target_link_libraries(client_library_test PRIVATE safetymap_client)
  endif()
  if(TARGET names_test)
    target_link_libraries(names_test PRIVATE safetymap_storage)  # writes an older build's names
  endif()
  foreach(in_process IN ITEMS admission_test field_check_test method_table_test reply_size_test)
    if(TARGET ${in_process})
      target_link_libraries(${in_process} PRIVATE safetymap_server)
    endif()
  endforeach()
  foreach(http_client IN ITEMS http_api_test map_view_test)
    if(TARGET ${http_client})
      target_link_libraries(${http_client} PRIVATE PkgConfig::HTTPLIB)  # its HTTP client
    endif()
  endforeach()
  if(TARGET http_bounds_test)
    # Its HTTP client, and the gzip and Brotli bodies it sends.
    pkg_check_modules(BROTLIENC REQUIRED IMPORTED_TARGET libbrotlienc)
    target_link_libraries(http_bounds_test PRIVATE PkgConfig::HTTPLIB ZLIB::ZLIB PkgConfig::BROTLIENC)
  endif()
  if(TARGET safetymap-load AND TARGET load_test)
    add_dependencies(load_test safetymap-load)
    target_link_libraries(load_test PRIVATE safetymap_load)
  endif()
endif()

# The dashboard in headless Debian Chromium through playwright-core, against a real safetymapd
# (tests/web). Default build only: it needs the npm packages that scripts/install-deps.sh
# installs into this build tree (npm ci).
if(TARGET safetymapd AND NOT SAFETYMAP_SANITIZE)
  add_test(NAME dashboard_browser_test
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/web/run-dashboard-test.sh ${PROJECT_BINARY_DIR})
  set_tests_properties(dashboard_browser_test PROPERTIES TIMEOUT 600)
endif()

# The layering rules of docs/architecture.md (section 2) on this source tree, and the check's
# own test: upward includes and links injected into a copy are each reported.
add_test(NAME layers_check COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/check-layers.sh
                                   ${PROJECT_SOURCE_DIR})
add_test(NAME layers_check_reports_violations
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/layers/check_layers_test.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(layers_check layers_check_reports_violations PROPERTIES TIMEOUT 120)

# Every C++ file formatted as .clang-format says, and the check's own test.
add_test(NAME format_check COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/check-format.sh
                                   ${PROJECT_SOURCE_DIR})
add_test(NAME format_check_reports_unformatted_files
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/format/check_format_test.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(format_check format_check_reports_unformatted_files PROPERTIES TIMEOUT 300)

# The installed C++ package (cmake/install.cmake, docs/clients.md): installed into a prefix in
# this build tree, the out-of-tree examples/cpp built with find_package, a program built with
# pkg-config alone, both run (the client ones against a real safetymapd). Default build only:
# a sanitizer build's archives need its runtime in every consumer.
set(SAFETYMAP_TEST_PYTHON python3)
if(EXISTS /usr/bin/python3)
  set(SAFETYMAP_TEST_PYTHON /usr/bin/python3)  # Debian's, with python3-grpcio
endif()
if(TARGET safetymapd AND NOT SAFETYMAP_SANITIZE)
  add_test(NAME install_package_test
           COMMAND ${SAFETYMAP_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/install/run_install_test.py
                   --source-dir ${PROJECT_SOURCE_DIR} --build-dir ${PROJECT_BINARY_DIR}
                   --cmake ${CMAKE_COMMAND} --cxx ${CMAKE_CXX_COMPILER}
                   --launcher "${CMAKE_CXX_COMPILER_LAUNCHER}")
  set_tests_properties(install_package_test PROPERTIES TIMEOUT 600)
endif()

# The Python client package (client/python, docs/clients.md): a venv in this build tree, pip
# install without a package index, its pytest suite (tests/python) against a real safetymapd.
if(TARGET safetymapd)
  add_test(NAME python_client_test
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/python/run_python_client_test.sh
                   ${SAFETYMAP_TEST_PYTHON} ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
  set_tests_properties(python_client_test PROPERTIES TIMEOUT 600)
endif()
