# storage/: persistence of robots and Safety Maps (SQLite or PostgreSQL). Independent of the
# physics in core/: map contents are opaque bytes here.
pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET libpq)
add_library(safetymap_storage
  deadline.cpp
  error.cpp
  postgres.cpp
  postgres_store.cpp
  schema.cpp
  sqlite.cpp
  sqlite_store.cpp
  store.cpp
  store_copy.cpp
  store_rules.cpp
  store_url.cpp)
target_include_directories(safetymap_storage PUBLIC ${PROJECT_SOURCE_DIR})
# sqlite.hpp includes <sqlite3.h> and postgres.hpp <libpq-fe.h>, so both are public.
target_link_libraries(safetymap_storage PUBLIC safetymap_util SQLite::SQLite3 PkgConfig::LIBPQ
  Threads::Threads PRIVATE spdlog::spdlog)
safetymap_warnings(safetymap_storage)
