#pragma once
// safetymapd's life: listen (health NOT_SERVING), open the database, register the shipped
// robots in a new database, serve (SERVING), and on SIGTERM/SIGINT shut down gracefully.
#include <functional>
#include <string_view>

#include "server/config.hpp"

namespace safetymap::server {

/// What only a test build of the daemon sets (safetymapd-testing, server/testing_main.cpp): the
/// shipped safetymapd has none.
struct DaemonHooks {
  std::function<void(std::string_view step)> after_write;  // after each database write
};

/// Runs the server until SIGTERM or SIGINT; returns the process exit status.
int run_daemon(const ServerConfig& config, const DaemonHooks& hooks = {});

/// safetymapd's main: --version, the flags and config file, logging, then run_daemon.
int daemon_main(int argc, char** argv, const DaemonHooks& hooks = {});

}  // namespace safetymap::server
