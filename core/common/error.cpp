#include "core/common/error.hpp"

#include <cstdlib>

#include "core/common/number_text.hpp"

namespace safetymap {

std::string format_number(double value) {
  // The fewest significant digits that read back as exactly `value` (%g style).
  for (int precision = 1; precision < 17; ++precision) {
    const std::string shorter = number_text(value, precision);
    if (std::strtod(shorter.c_str(), nullptr) == value) return shorter;
  }
  return number_text(value, 17);
}

}  // namespace safetymap
