// The one number formatter against printf, the independent reference: %.17g reads back
// exactly, and fixed_text equals %.<n>f digit for digit.
#include "core/common/number_text.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <random>

namespace safetymap {
namespace {

std::string printf_fixed(double value, int decimals) {
  char buffer[400];
  std::snprintf(buffer, sizeof buffer, "%.*f", decimals, value);
  return buffer;
}

TEST(NumberText, FixedTextMatchesPrintfOnRandomValues) {
  std::mt19937_64 random(20261217);
  std::uniform_real_distribution<double> exponent(-12, 12), sign(-1, 1);
  for (int i = 0; i < 20000; ++i) {
    const double value = std::copysign(std::pow(10.0, exponent(random)), sign(random));
    for (int decimals : {0, 1, 2, 3, 6}) {
      ASSERT_EQ(fixed_text(value, decimals), printf_fixed(value, decimals))
          << "value " << number_text(value) << " decimals " << decimals;
    }
  }
}

TEST(NumberText, FixedTextEdgeCases) {
  EXPECT_EQ(fixed_text(2.345, 1), "2.3");
  EXPECT_EQ(fixed_text(0.5, 0), printf_fixed(0.5, 0));  // ties: the same rule as printf
  EXPECT_EQ(fixed_text(1.5, 0), printf_fixed(1.5, 0));
  EXPECT_EQ(fixed_text(-0.0, 2), printf_fixed(-0.0, 2));
  EXPECT_EQ(fixed_text(std::numeric_limits<double>::max(), 0),
            printf_fixed(std::numeric_limits<double>::max(), 0));
  EXPECT_EQ(fixed_text(std::nan(""), 2), "nan");
  EXPECT_EQ(fixed_text(-std::numeric_limits<double>::infinity(), 2), "-inf");
}

TEST(NumberText, ShortestTextReadsBackExactly) {
  std::mt19937_64 random(7);
  std::uniform_int_distribution<std::uint64_t> bits;
  int checked = 0;
  while (checked < 20000) {
    const std::uint64_t b = bits(random);
    double value;
    std::memcpy(&value, &b, sizeof value);
    if (!std::isfinite(value)) continue;
    ++checked;
    ASSERT_EQ(std::strtod(number_text(value).c_str(), nullptr), value) << number_text(value, 17);
    ASSERT_EQ(std::strtod(number_text(value, 17).c_str(), nullptr), value);
  }
}

}  // namespace
}  // namespace safetymap
