#pragma once
// The one number formatter of the project's text output (tables, CSV, JSON, messages).
#include <string>

namespace safetymap {

/// `value` as text. significant_digits = 0: the shortest text that reads back (strtod) as
/// exactly `value` (std::to_chars), e.g. 0.1; n > 0: printf's %.<n>g (17 reads back exactly
/// too, e.g. 0.10000000000000001). NaN and infinities: "nan", "inf", "-inf".
std::string number_text(double value, int significant_digits = 0);

/// `value` with exactly `decimals` digits after the point (printf's %.<decimals>f), for figures
/// people read in reports and progress lines, e.g. fixed_text(2.345, 1) == "2.3".
std::string fixed_text(double value, int decimals);

}  // namespace safetymap
