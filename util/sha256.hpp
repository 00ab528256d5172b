#pragma once
// SHA-256 (FIPS 180-4) through OpenSSL's EVP interface, used for blob checksums and robot
// content hashes.
#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>

struct evp_md_ctx_st;  // OpenSSL's EVP_MD_CTX

namespace safetymap {

/// Incremental SHA-256: update() any number of times, then finish().
class Sha256 {
 public:
  using Digest = std::array<std::uint8_t, 32>;

  /// Throws std::runtime_error when OpenSSL cannot set up a SHA-256 context.
  Sha256();

  void reset();
  Sha256& update(const void* data, std::size_t size);
  Sha256& update(std::string_view data) { return update(data.data(), data.size()); }
  /// Returns the digest and resets the object for a new message.
  Digest finish();

 private:
  struct FreeContext {
    void operator()(evp_md_ctx_st* context) const;
  };
  std::unique_ptr<evp_md_ctx_st, FreeContext> context_;
};

/// Lower-case hexadecimal of arbitrary bytes.
std::string to_hex(std::span<const std::uint8_t> bytes);

/// Lower-case hex SHA-256 of data (64 characters).
std::string sha256_hex(std::string_view data);

}  // namespace safetymap
