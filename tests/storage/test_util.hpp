#pragma once
// Helpers shared by the storage tests: temporary directories, deterministic data, raw SQL.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "storage/error.hpp"
#include "storage/sqlite/database.hpp"
#include "storage/store.hpp"
#include "util/sha256.hpp"

namespace safetymap::storage {

/// Lets GoogleTest print error kinds by name.
inline void PrintTo(ErrorKind kind, std::ostream* os) {
  *os << to_string(kind);
}

namespace test {

/// A fresh directory under the system temp dir, removed with everything in it.
class TempDir {
 public:
  TempDir() {
    std::string pattern =
        (std::filesystem::temp_directory_path() / "safetymap-storage-XXXXXX").string();
    if (mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
    path_ = pattern;
  }
  ~TempDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::filesystem::path& path() const { return path_; }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

/// Deterministic pseudo-random bytes for a seed, with runs of zero bytes at the start, the end and
/// every 4096 bytes, so that binary round trips are tested with embedded NULs.
inline std::string random_bytes(std::size_t size, std::uint64_t seed) {
  std::mt19937_64 engine(seed);
  std::string bytes(size, '\0');
  for (std::size_t i = 0; i < size; ++i) {
    bytes[i] = (i % 4096 < 7 || i + 5 >= size) ? '\0' : static_cast<char>(engine() & 0xff);
  }
  return bytes;
}

inline std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + path);
  std::ostringstream content;
  content << in.rdbuf();
  return content.str();
}

inline std::string file_sha256(const std::string& path) {
  return sha256_hex(read_file(path));
}

/// Opens a plain connection (no store), as an external tool would.
inline Database raw_connection(const std::string& path, int flags = SQLITE_OPEN_READWRITE) {
  return Database(path, flags);
}

inline std::int64_t query_int(Database& db, const std::string& sql) {
  Statement statement(db, sql, "test query");
  if (!statement.step()) throw std::runtime_error("no row: " + sql);
  return statement.column_int64(0);
}

inline std::int64_t query_int(const std::string& path, const std::string& sql) {
  Database db = raw_connection(path, SQLITE_OPEN_READONLY);
  return query_int(db, sql);
}

inline NewRobot make_robot(const std::string& name, int variant = 0) {
  return NewRobot{
      name, "<robot name=\"arm" + std::to_string(variant) + "\"><link name=\"base\"/></robot>",
      "base", "tool" + std::to_string(variant),
      R"({"payload_kg":)" + std::to_string(variant) + "}"};
}

/// A map with `count` blobs of `size` bytes each (kind "samples"), plus one small "summary".
inline NewMap make_map(std::int64_t robot_id, const std::string& params_hash, std::size_t count,
                       std::size_t size, std::uint64_t seed) {
  NewMap map{robot_id,
             R"({"params":")" + params_hash + "\"}",
             params_hash,
             static_cast<std::int64_t>(count * 10),
             {}};
  for (std::size_t i = 0; i < count; ++i) {
    map.blobs.push_back(
        {"samples", static_cast<std::int64_t>(i), random_bytes(size, seed * 1000 + i)});
  }
  map.blobs.push_back({"summary", 0, "summary of " + params_hash});
  return map;
}

/// The blobs of one kind, as put_map received them, in seq order.
inline std::vector<Blob> blobs_of_kind(const NewMap& map, const std::string& kind) {
  std::vector<Blob> out;
  for (const Blob& blob : map.blobs) {
    if (blob.kind == kind) out.push_back(blob);
  }
  std::sort(out.begin(), out.end(), [](const Blob& a, const Blob& b) { return a.seq < b.seq; });
  return out;
}

/// Matches a StorageError of the given kind whose message contains substring.
MATCHER_P2(IsStorageError, kind, substring, "") {
  *result_listener << "kind " << to_string(arg.kind()) << ", message \"" << arg.what() << "\"";
  return arg.kind() == kind &&
         std::string_view(arg.what()).find(substring) != std::string_view::npos;
}

}  // namespace test
}  // namespace safetymap::storage

/// EXPECT that `statement` throws StorageError of `kind` with `substring` in its message.
#define EXPECT_STORAGE_ERROR(statement, kind, substring)             \
  EXPECT_THAT([&] { statement; },                                    \
              ::testing::Throws<::safetymap::storage::StorageError>( \
                  ::safetymap::storage::test::IsStorageError(kind, substring)))
