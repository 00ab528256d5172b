#include "cli/progress_bar.hpp"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <string>

#include "core/common/number_text.hpp"

namespace safetymap::client {

ProgressBar::ProgressBar(std::ostream& err, bool wanted)
    : err_(err), drawing_(wanted && &err == &std::cerr && isatty(STDERR_FILENO) == 1) {}

void ProgressBar::draw(std::string_view phase, double fraction) {
  if (!drawing_) return;
  fraction = std::clamp(fraction, 0.0, 1.0);
  const int percent = static_cast<int>(std::lround(fraction * 100));
  if (phase == phase_ && percent == last_percent_) return;
  if (line_open_ && phase != phase_) end_line();
  phase_ = phase;
  last_percent_ = percent;
  constexpr int kWidth = 30;
  const int filled = static_cast<int>(std::lround(fraction * kWidth));
  const double elapsed_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  err_ << '\r' << phase << " [" << std::string(static_cast<std::size_t>(filled), '#')
       << std::string(static_cast<std::size_t>(kWidth - filled), '.') << "] ";
  if (percent < 100) err_ << ' ';
  if (percent < 10) err_ << ' ';
  err_ << percent << "%  " << fixed_text(elapsed_s, 1) << " s" << std::flush;
  line_open_ = true;
}

void ProgressBar::end_line() {
  if (!line_open_) return;
  err_ << '\n' << std::flush;
  line_open_ = false;
}

}  // namespace safetymap::client
