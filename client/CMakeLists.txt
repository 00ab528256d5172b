# client/: the client libraries of safetymapd, in C++ (library/) and Python (python/).

# The C++ client library (safetymap::Client over the generated stubs; installed as
# SafetyMap::client, docs/clients.md). Only the generated proto code and gRPC below it.
add_library(safetymap_client library/client.cpp)
target_include_directories(safetymap_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(safetymap_client PUBLIC safetymap_proto gRPC::grpc++)
safetymap_warnings(safetymap_client)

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
