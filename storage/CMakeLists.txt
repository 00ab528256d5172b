# storage/: persistence of robots and Safety Maps (SQLite or PostgreSQL). Independent of the
# physics in core/: map contents are opaque bytes here.
# - safetymap_storage_neutral: the Store interface, its rules, errors, deadlines, the schema's
#   versions and the copy between stores; neither SQLite nor libpq.
# - safetymap_storage_sqlite (sqlite/) and safetymap_storage_postgres (postgres/): one backend
#   each, with its connection and migrations; neither links the other.
# - safetymap_storage: the --db parser that opens either backend (what the layers above link).
pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET libpq)
add_library(safetymap_storage_neutral
  deadline.cpp
  error.cpp
  schema_versions.cpp
  store.cpp
  store_copy.cpp
  store_rules.cpp)
target_include_directories(safetymap_storage_neutral PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(safetymap_storage_neutral PUBLIC safetymap_util Threads::Threads)
safetymap_warnings(safetymap_storage_neutral)

add_subdirectory(sqlite)
add_subdirectory(postgres)

add_library(safetymap_storage store_url.cpp)
target_link_libraries(safetymap_storage PUBLIC safetymap_storage_neutral safetymap_storage_sqlite
  safetymap_storage_postgres)
safetymap_warnings(safetymap_storage)
