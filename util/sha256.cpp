#include "util/sha256.hpp"

#include <openssl/evp.h>

#include <stdexcept>

namespace safetymap {
namespace {

[[noreturn]] void openssl_failed(const char* step) {
  throw std::runtime_error(std::string("SHA-256: OpenSSL ") + step + " failed");
}

}  // namespace

void Sha256::FreeContext::operator()(evp_md_ctx_st* context) const {
  EVP_MD_CTX_free(context);
}

Sha256::Sha256() : context_(EVP_MD_CTX_new()) {
  if (!context_) openssl_failed("EVP_MD_CTX_new");
  reset();
}

void Sha256::reset() {
  if (EVP_DigestInit_ex(context_.get(), EVP_sha256(), nullptr) != 1) {
    openssl_failed("EVP_DigestInit_ex");
  }
}

Sha256& Sha256::update(const void* data, std::size_t size) {
  if (size > 0 && EVP_DigestUpdate(context_.get(), data, size) != 1) {
    openssl_failed("EVP_DigestUpdate");
  }
  return *this;
}

Sha256::Digest Sha256::finish() {
  Digest digest;
  unsigned int length = 0;
  if (EVP_DigestFinal_ex(context_.get(), digest.data(), &length) != 1 || length != digest.size()) {
    openssl_failed("EVP_DigestFinal_ex");
  }
  reset();
  return digest;
}

std::string to_hex(std::span<const std::uint8_t> bytes) {
  static constexpr char kDigits[] = "0123456789abcdef";
  std::string out;
  out.reserve(2 * bytes.size());
  for (const std::uint8_t b : bytes) {
    out += kDigits[b >> 4];
    out += kDigits[b & 0x0f];
  }
  return out;
}

std::string sha256_hex(std::string_view data) {
  return to_hex(Sha256().update(data).finish());
}

}  // namespace safetymap
