#pragma once
// Runs the safetymap binary as a user would and captures stdout, stderr and the exit status.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>

namespace safetymap::testing {

struct CliRun {
  int status = -1;
  std::string out;
  std::string err;
};

/// Counts non-overlapping occurrences of `part` in `text` (log lines, messages).
inline std::size_t occurrences(const std::string& text, const std::string& part) {
  std::size_t n = 0;
  for (std::size_t at = text.find(part); at != std::string::npos;
       at = text.find(part, at + part.size()))
    ++n;
  return n;
}

inline const std::string kCliBinary = std::string(SAFETYMAP_BINARY_DIR) + "/cli/safetymap";

/// Runs the safetymap CLI (or `binary`) with `args` (shell words), capturing stdout, stderr and
/// the exit status.
inline CliRun run_cli(const std::string& args, const std::string& binary = kCliBinary) {
  // One stderr file per call: ctest -j runs tests in parallel processes, tests run threads.
  static std::atomic<int> counter{0};
  const std::string err_path = ::testing::TempDir() + "cli_stderr_" + std::to_string(getpid()) +
                               "_" + std::to_string(counter++) + ".txt";
  const std::string command = binary + " " + args + " 2>" + err_path;
  CliRun result;
  FILE* pipe = popen(command.c_str(), "r");
  char buffer[4096];
  while (std::size_t n = fread(buffer, 1, sizeof(buffer), pipe)) result.out.append(buffer, n);
  const int raw = pclose(pipe);
  result.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  {
    std::ifstream err(err_path);
    result.err.assign(std::istreambuf_iterator<char>(err), {});
  }
  std::remove(err_path.c_str());
  return result;
}

// Runs the safetymap binary with its stderr on a pseudo-terminal (util-linux `script`), as at an
// interactive shell; stdout is discarded. Returns what the terminal showed and the exit status.
inline CliRun run_cli_on_terminal(const std::string& args) {
  const std::string typescript =
      ::testing::TempDir() + "cli_terminal_" + std::to_string(getpid()) + ".txt";
  const std::string command =
      "script -qec '" + kCliBinary + " " + args + " >/dev/null' " + typescript;
  CliRun result;
  const int raw = std::system(command.c_str());
  result.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  std::ifstream err(typescript);
  result.err.assign(std::istreambuf_iterator<char>(err), {});
  std::remove(typescript.c_str());
  return result;
}

}  // namespace safetymap::testing
