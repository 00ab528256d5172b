#pragma once
// The instruction-set check for binaries built with -march (CMakeLists.txt, SAFETYMAP_MARCH).
#include <string>

namespace safetymap {

/// Empty when this CPU has every instruction-set extension the build was compiled to use
/// (x86-64-v2 by default: SSE3, SSSE3, SSE4.1, SSE4.2, POPCNT), otherwise the missing ones,
/// comma-separated. Called first thing in main(), so an older CPU gets a message, not SIGILL.
std::string missing_cpu_features();

/// Empty when missing_cpu_features() is, otherwise the message `program` prints before it exits:
/// the missing extensions and how to build for this CPU.
std::string unsupported_cpu_message(const std::string& program);

}  // namespace safetymap
