#include "core/common/number_text.hpp"

#include <charconv>
#include <cmath>

namespace safetymap {

std::string number_text(double value, int significant_digits) {
  if (std::isnan(value)) return "nan";
  if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
  char buffer[64];
  const std::to_chars_result result =
      significant_digits > 0 ? std::to_chars(buffer, buffer + sizeof(buffer), value,
                                             std::chars_format::general, significant_digits)
                             : std::to_chars(buffer, buffer + sizeof(buffer), value);
  return std::string(buffer, result.ptr);
}

std::string fixed_text(double value, int decimals) {
  if (std::isnan(value)) return "nan";
  if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
  char buffer[400];  // DBL_MAX in %f is 309 digits
  const std::to_chars_result result =
      std::to_chars(buffer, buffer + sizeof(buffer), value, std::chars_format::fixed, decimals);
  if (result.ec != std::errc()) return number_text(value);
  return std::string(buffer, result.ptr);
}

}  // namespace safetymap
