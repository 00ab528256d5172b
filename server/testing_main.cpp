// safetymapd-testing: safetymapd with the crash tests' fault injection, built with the tests and
// never installed (the shipped safetymapd has neither the flag nor the hook). With
// --testing-fault-injection and SAFETYMAPD_TESTING_KILL_AFTER_WRITES=k in its environment it
// kills itself with SIGKILL right after its k-th database write (docs/reliability.md).
#include <atomic>
#include <csignal>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "server/daemon.hpp"
#include "server/logging.hpp"

namespace {

using namespace safetymap::server;

constexpr const char* kFlag = "--testing-fault-injection";
constexpr const char* kKillAfterWritesVariable = "SAFETYMAPD_TESTING_KILL_AFTER_WRITES";

// Kills the process right after the k-th database write; none without the variable.
std::function<void(std::string_view)> kill_after_writes_hook() {
  const char* text = std::getenv(kKillAfterWritesVariable);
  if (text == nullptr) return {};
  char* end = nullptr;
  const long long k = std::strtoll(text, &end, 10);
  if (*text == '\0' || *end != '\0' || k < 1) {
    throw std::runtime_error(std::string(kKillAfterWritesVariable) + ": '" + text +
                             "' must be an integer >= 1");
  }
  auto writes = std::make_shared<std::atomic<long long>>(0);
  return [writes, k](std::string_view step) {
    if (++*writes != k) return;
    log_event(spdlog::level::warn, "testing_fault_kill",
              {LogField::integer("write", k), LogField::text("step", std::string(step))});
    std::raise(SIGKILL);
  };
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<char*> args;
  bool inject = false;
  for (int i = 0; i < argc; ++i) {
    if (i > 0 && std::string(argv[i]) == kFlag) {
      inject = true;
    } else {
      args.push_back(argv[i]);
    }
  }
  args.push_back(nullptr);
  DaemonHooks hooks;
  if (inject) {
    try {
      hooks.after_write = kill_after_writes_hook();
    } catch (const std::exception& e) {
      std::cerr << "safetymapd-testing: " << e.what() << "\n";
      return 1;
    }
    if (hooks.after_write) {
      std::cerr << "safetymapd-testing: " << kKillAfterWritesVariable << "="
                << std::getenv(kKillAfterWritesVariable)
                << ": killing itself after that many database writes\n";
    }
  }
  return daemon_main(static_cast<int>(args.size()) - 1, args.data(), hooks);
}
