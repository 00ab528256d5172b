# The PostgreSQL backend: its connection, its store and its migrations.
add_library(safetymap_storage_postgres connection.cpp migrations.cpp postgres_store.cpp)
# connection.hpp includes <libpq-fe.h>, so libpq is public.
target_link_libraries(safetymap_storage_postgres PUBLIC safetymap_storage_neutral
  PkgConfig::LIBPQ PRIVATE spdlog::spdlog)
safetymap_warnings(safetymap_storage_postgres)
