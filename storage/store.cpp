#include "storage/store.hpp"

#include <algorithm>
#include <utility>

#include "util/sha256.hpp"

namespace safetymap::storage {
namespace {

// Hashes a field as its 8-byte little-endian length followed by its bytes, so that no two
// different field lists hash the same input.
void update_field(Sha256& hash, std::string_view field) {
  std::uint8_t length[8];
  for (int i = 0; i < 8; ++i) length[i] = static_cast<std::uint8_t>(field.size() >> (8 * i));
  hash.update(length, sizeof length).update(field);
}

}  // namespace

std::string robot_content_hash(const NewRobot& robot) {
  Sha256 hash;
  update_field(hash, "safetymap.robot.v1");  // domain separation / format version
  update_field(hash, robot.urdf);
  update_field(hash, robot.base_link);
  update_field(hash, robot.tip_link);
  update_field(hash, robot.overrides_json);
  return to_hex(hash.finish());
}

std::string map_checksum(std::vector<BlobDigest> digests) {
  std::sort(digests.begin(), digests.end(), [](const BlobDigest& a, const BlobDigest& b) {
    return a.kind != b.kind ? a.kind < b.kind : a.seq < b.seq;
  });
  Sha256 hash;
  for (const BlobDigest& digest : digests) {
    hash.update(digest.kind + '\0' + std::to_string(digest.seq) + '\0' + digest.sha256 + '\n');
  }
  return to_hex(hash.finish());
}

std::string map_checksum(const std::vector<Blob>& blobs) {
  std::vector<BlobDigest> digests;
  digests.reserve(blobs.size());
  for (const Blob& blob : blobs) digests.push_back({blob.kind, blob.seq, sha256_hex(blob.data)});
  return map_checksum(std::move(digests));
}

}  // namespace safetymap::storage
