# util/: general utilities below storage/ and the layers above it (SHA-256, reading a private
# file); nothing of the project's own.
add_library(safetymap_util private_file.cpp sha256.cpp)
target_include_directories(safetymap_util PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(safetymap_util PRIVATE OpenSSL::Crypto)
safetymap_warnings(safetymap_util)
