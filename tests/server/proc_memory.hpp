#pragma once
// A process's memory as /proc shows it, for the tests that hold safetymapd to its budget.
#include <sys/types.h>

#include <cstddef>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

namespace safetymap::testing {

/// A /proc/PID/status figure in bytes ("VmRSS", "VmHWM").
inline std::size_t proc_bytes(pid_t pid, const std::string& field) {
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind(field + ":", 0) == 0) return std::stoull(line.substr(field.size() + 1)) * 1024;
  }
  ADD_FAILURE() << field << " not in /proc/" << pid << "/status";
  return 0;
}

}  // namespace safetymap::testing
