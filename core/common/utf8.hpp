#pragma once
// Strict UTF-8 (RFC 3629): no overlong forms, no surrogates, nothing above U+10FFFF.

#include <cstddef>
#include <string_view>

namespace safetymap {

/// One decoded UTF-8 sequence; `bytes` is 0 for an invalid one.
struct Utf8CodePoint {
  char32_t value = 0;
  std::size_t bytes = 0;
};

/// The sequence that starts at byte `at` of `text` (at < text.size()).
Utf8CodePoint decode_utf8(std::string_view text, std::size_t at);

/// The byte at which `text` stops being valid UTF-8, or npos if all of it is.
std::size_t first_invalid_utf8(std::string_view text);

}  // namespace safetymap
