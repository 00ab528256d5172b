#pragma once
// The CLI's one progress bar (local and remote build-map): drawn on stderr only when stderr is
// a terminal, so that logs and pipes get no carriage-return frames.
#include <chrono>
#include <iosfwd>
#include <string_view>

namespace safetymap::client {

class ProgressBar {
 public:
  /// Draws nothing unless `wanted` and `err` is the process's stderr on a terminal.
  ProgressBar(std::ostream& err, bool wanted);
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;
  ~ProgressBar() { end_line(); }

  bool drawing() const { return drawing_; }
  /// One frame: `phase` (e.g. "building"), the bar and percent, the seconds since construction.
  /// A new phase starts on a new line; frames that would look the same are skipped.
  void draw(std::string_view phase, double fraction);
  /// Ends the bar's line, if one was drawn.
  void end_line();

 private:
  std::ostream& err_;
  bool drawing_;
  bool line_open_ = false;
  std::string_view phase_;
  int last_percent_ = -1;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

}  // namespace safetymap::client
