# The SQLite backend: its connection and statements, its store and its migrations.
add_library(safetymap_storage_sqlite database.cpp migrations.cpp sqlite_store.cpp)
# database.hpp includes <sqlite3.h>, so SQLite is public.
target_link_libraries(safetymap_storage_sqlite PUBLIC safetymap_storage_neutral SQLite::SQLite3
  PRIVATE spdlog::spdlog)
safetymap_warnings(safetymap_storage_sqlite)
