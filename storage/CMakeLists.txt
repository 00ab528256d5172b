# storage/: persistence of robots and Safety Maps (SQLite). Independent of the physics in core/:
# map contents are opaque bytes here.
add_library(safetymap_storage
  error.cpp
  schema.cpp
  sha256.cpp
  sqlite.cpp
  sqlite_store.cpp
  store.cpp)
target_include_directories(safetymap_storage PUBLIC ${PROJECT_SOURCE_DIR})
# sqlite.hpp includes <sqlite3.h>, so SQLite is part of the public interface.
target_link_libraries(safetymap_storage PUBLIC SQLite::SQLite3 Threads::Threads
  PRIVATE spdlog::spdlog OpenSSL::Crypto)
safetymap_warnings(safetymap_storage)
