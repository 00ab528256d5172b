#pragma once
// Internal: what every backend checks and computes the same way (validation of what is stored,
// the messages of refused writes and of corrupt data, the binary form of refined q vectors).
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "storage/store.hpp"

namespace safetymap::storage::rules {

std::int64_t now_unix_ms();

/// "blob (kind 'samples', seq 3)".
std::string describe_blob(std::string_view kind, std::int64_t seq);

/// Throw kInvalidArgument naming the field for what no backend may store.
void validate(const NewRobot& robot);
void validate(const NewMap& map);  // blobs and refined extremes

/// The SHA-256 digest of every blob, in the order given (computed outside any lock, so that
/// concurrent writers overlap their hashing).
std::vector<BlobDigest> digest_blobs(const std::vector<Blob>& blobs);

/// The record a new map gets (id 0 until inserted): complete, created now, with its checksum.
MapRecord new_map_record(const NewMap& map, const std::vector<BlobDigest>& digests);

/// ASCII letters lower-cased (as SQLite's NOCASE compares); other bytes unchanged.
std::string ascii_folded(std::string_view text);

/// Whether `name` is the robot's name or one of its other names, exactly.
bool has_name(const RobotRecord& robot, std::string_view name);

/// The kAlreadyExists error for a name taken by `clash` (exactly, or regardless of ASCII case),
/// as its name or as one of its other names.
[[noreturn]] void throw_name_clash(const NewRobot& robot, const RobotRecord& clash);

/// The kCorrupt error of a blob whose bytes do not match its stored SHA-256.
[[noreturn]] void throw_blob_mismatch(const std::string& where, const BlobDigest& stored,
                                      const std::string& computed);

/// Throws kCorrupt when a map's stored figures do not match their stored SHA-256.
void check_figures_digest(std::int64_t map_id, const std::string& stored_sha256,
                          const std::string& data);

/// Throws kCorrupt when a figure column does not match its stored SHA-256.
void check_figure_column_digest(std::int64_t map_id, const std::string& name,
                                const std::string& stored_sha256, const std::string& data);

/// Throws kInvalidArgument for an empty, NUL-holding or repeated column name.
void validate(std::string_view operation, const std::vector<FigureColumn>& columns);

/// Checks a map's blob digests (computed from the data read) against its stored checksum.
void check_map_checksum(const std::string& where, const MapRecord& map,
                        std::vector<BlobDigest> digests);

/// q as little-endian binary64, and back (kCorrupt for a length that is not a multiple of 8).
std::string encode_doubles(const std::vector<double>& values);
std::vector<double> decode_doubles(const std::string& bytes, std::string_view where);

}  // namespace safetymap::storage::rules
