#include "storage/store_rules.hpp"

#include <algorithm>
#include <bit>
#include <chrono>
#include <tuple>

#include "util/sha256.hpp"

namespace safetymap::storage::rules {
namespace {

[[noreturn]] void throw_invalid(std::string_view operation, const std::string& what) {
  throw StorageError(ErrorKind::kInvalidArgument, std::string(operation) + ": " + what);
}

void validate_refined(const NewMap& map) {
  for (const RefinedExtremeRow& row : map.refined) {
    if (row.figure != "mass_max" && row.figure != "mass_min" && row.figure != "omega_zero_max" &&
        row.figure != "omega_free_max") {
      throw_invalid("put map", "refined extreme figure '" + row.figure + "' is unknown");
    }
    if (row.cuboid < 0 || row.direction < 0) {
      throw_invalid("put map", "refined extreme of cuboid " + std::to_string(row.cuboid) +
                                   ", direction " + std::to_string(row.direction) +
                                   ": indices must not be negative");
    }
  }
}

}  // namespace

std::int64_t now_unix_ms() {
  using namespace std::chrono;
  return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}

std::string describe_blob(std::string_view kind, std::int64_t seq) {
  return "blob (kind '" + std::string(kind) + "', seq " + std::to_string(seq) + ")";
}

void validate(const NewRobot& robot) {
  if (robot.name.empty()) throw_invalid("put robot", "name must not be empty");
  if (robot.urdf.empty()) throw_invalid("put robot", "urdf must not be empty");
}

void validate(const NewMap& map) {
  constexpr std::string_view kOperation = "put map";
  if (map.params_hash.empty()) throw_invalid(kOperation, "params_hash must not be empty");
  if (map.sample_count < 0) {
    throw_invalid(kOperation, "sample_count must not be negative (got " +
                                  std::to_string(map.sample_count) + ")");
  }
  std::vector<const Blob*> order;
  for (const Blob& blob : map.blobs) {
    if (blob.kind.empty()) throw_invalid(kOperation, "blob kind must not be empty");
    if (blob.kind.find('\0') != std::string::npos) {
      throw_invalid(kOperation, "blob kind must not contain NUL bytes");
    }
    if (blob.seq < 0) {
      throw_invalid(kOperation, describe_blob(blob.kind, blob.seq) + " has a negative seq");
    }
    order.push_back(&blob);
  }
  const auto key = [](const Blob* blob) { return std::tie(blob->kind, blob->seq); };
  std::sort(order.begin(), order.end(),
            [&](const Blob* a, const Blob* b) { return key(a) < key(b); });
  const auto duplicate = std::adjacent_find(
      order.begin(), order.end(), [&](const Blob* a, const Blob* b) { return key(a) == key(b); });
  if (duplicate != order.end()) {
    throw_invalid(kOperation, "duplicate " + describe_blob((*duplicate)->kind, (*duplicate)->seq));
  }
  validate_refined(map);
  validate(kOperation, map.figure_columns);
}

std::vector<BlobDigest> digest_blobs(const std::vector<Blob>& blobs) {
  std::vector<BlobDigest> digests;
  digests.reserve(blobs.size());
  for (const Blob& blob : blobs) digests.push_back({blob.kind, blob.seq, sha256_hex(blob.data)});
  return digests;
}

MapRecord new_map_record(const NewMap& map, const std::vector<BlobDigest>& digests) {
  return {0,
          map.robot_id,
          map.params_json,
          map.params_hash,
          std::string(kMapStatusComplete),
          map.sample_count,
          now_unix_ms(),
          map_checksum(digests)};
}

std::string ascii_folded(std::string_view text) {
  std::string folded(text);
  for (char& c : folded) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  return folded;
}

bool has_name(const RobotRecord& robot, std::string_view name) {
  return robot.name == name || std::find(robot.other_names.begin(), robot.other_names.end(),
                                         name) != robot.other_names.end();
}

void throw_name_clash(const NewRobot& robot, const RobotRecord& clash) {
  // The name of `clash` that is taken: the exact one if any, else the one equal up to case.
  std::string taken = clash.name;
  if (has_name(clash, robot.name)) {
    taken = robot.name;
  } else if (ascii_folded(clash.name) != ascii_folded(robot.name)) {
    for (const std::string& other : clash.other_names) {
      if (ascii_folded(other) == ascii_folded(robot.name)) taken = other;
    }
  }
  const std::string owner = taken == clash.name
                                ? "robot " + std::to_string(clash.id)
                                : "robot " + std::to_string(clash.id) + " '" + clash.name + "'";
  if (taken == robot.name) {
    throw StorageError(ErrorKind::kAlreadyExists, "put robot: robot name '" + robot.name +
                                                      "' is already used by " + owner +
                                                      " with different content");
  }
  const std::string which =
      taken == clash.name ? owner + " '" + clash.name + "'" : "'" + taken + "', a name of " + owner;
  throw StorageError(ErrorKind::kAlreadyExists, "put robot: robot name '" + robot.name +
                                                    "' differs only in letter case from " + which +
                                                    "; names are unique regardless of case");
}

void throw_blob_mismatch(const std::string& where, const BlobDigest& stored,
                         const std::string& computed) {
  throw StorageError(ErrorKind::kCorrupt, where + " " + describe_blob(stored.kind, stored.seq) +
                                              " is corrupt: sha256 mismatch (stored " +
                                              stored.sha256 + ", computed " + computed + ")");
}

void check_figures_digest(std::int64_t map_id, const std::string& stored_sha256,
                          const std::string& data) {
  const std::string computed = sha256_hex(data);
  if (computed != stored_sha256) {
    throw StorageError(ErrorKind::kCorrupt, "read map figures: map " + std::to_string(map_id) +
                                                " figures are corrupt: sha256 mismatch (stored " +
                                                stored_sha256 + ", computed " + computed + ")");
  }
}

void check_figure_column_digest(std::int64_t map_id, const std::string& name,
                                const std::string& stored_sha256, const std::string& data) {
  const std::string computed = sha256_hex(data);
  if (computed != stored_sha256) {
    throw StorageError(ErrorKind::kCorrupt, "read map figures: map " + std::to_string(map_id) +
                                                " figure column '" + name +
                                                "' is corrupt: sha256 mismatch (stored " +
                                                stored_sha256 + ", computed " + computed + ")");
  }
}

void validate(std::string_view operation, const std::vector<FigureColumn>& columns) {
  std::vector<std::string_view> names;
  for (const FigureColumn& column : columns) {
    if (column.name.empty()) throw_invalid(operation, "figure column name must not be empty");
    if (column.name.find('\0') != std::string::npos)
      throw_invalid(operation, "figure column name must not contain NUL bytes");
    names.push_back(column.name);
  }
  std::sort(names.begin(), names.end());
  const auto repeated = std::adjacent_find(names.begin(), names.end());
  if (repeated != names.end())
    throw_invalid(operation, "duplicate figure column '" + std::string(*repeated) + "'");
}

void check_map_checksum(const std::string& where, const MapRecord& map,
                        std::vector<BlobDigest> digests) {
  const std::string computed = map_checksum(std::move(digests));
  if (computed != map.checksum) {
    throw StorageError(ErrorKind::kCorrupt, where + " is corrupt: map checksum mismatch (stored " +
                                                map.checksum + ", computed " + computed + ")");
  }
}

std::string encode_doubles(const std::vector<double>& values) {
  std::string out;
  out.reserve(values.size() * 8);
  for (double v : values) {
    const auto bits = std::bit_cast<std::uint64_t>(v);
    for (int b = 0; b < 8; ++b) out.push_back(static_cast<char>((bits >> (8 * b)) & 0xff));
  }
  return out;
}

std::vector<double> decode_doubles(const std::string& bytes, std::string_view where) {
  if (bytes.size() % 8 != 0) {
    throw StorageError(ErrorKind::kCorrupt, std::string(where) + ": q has " +
                                                std::to_string(bytes.size()) +
                                                " bytes, not a multiple of 8");
  }
  std::vector<double> out(bytes.size() / 8);
  for (std::size_t i = 0; i < out.size(); ++i) {
    std::uint64_t bits = 0;
    for (int b = 0; b < 8; ++b) {
      bits |= std::uint64_t{static_cast<unsigned char>(bytes[8 * i + b])} << (8 * b);
    }
    out[i] = std::bit_cast<double>(bits);
  }
  return out;
}

}  // namespace safetymap::storage::rules
