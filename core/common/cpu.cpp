#include "core/common/cpu.hpp"

namespace safetymap {

std::string missing_cpu_features() {
  std::string missing;
  [[maybe_unused]] const auto need = [&missing](bool present, const char* name) {
    if (present) return;
    if (!missing.empty()) missing += ", ";
    missing += name;
  };
#if defined(__x86_64__)
  __builtin_cpu_init();
#if defined(__SSE3__)
  need(__builtin_cpu_supports("sse3"), "sse3");
#endif
#if defined(__SSSE3__)
  need(__builtin_cpu_supports("ssse3"), "ssse3");
#endif
#if defined(__SSE4_1__)
  need(__builtin_cpu_supports("sse4.1"), "sse4.1");
#endif
#if defined(__SSE4_2__)
  need(__builtin_cpu_supports("sse4.2"), "sse4.2");
#endif
#if defined(__POPCNT__)
  need(__builtin_cpu_supports("popcnt"), "popcnt");
#endif
#if defined(__AVX__)
  need(__builtin_cpu_supports("avx"), "avx");
#endif
#if defined(__AVX2__)
  need(__builtin_cpu_supports("avx2"), "avx2");
#endif
#if defined(__FMA__)
  need(__builtin_cpu_supports("fma"), "fma");
#endif
#endif
  return missing;
}

std::string unsupported_cpu_message(const std::string& program) {
  const std::string missing = missing_cpu_features();
  if (missing.empty()) return {};
  return program + ": this CPU lacks " + missing +
         ", which this build uses (SAFETYMAP_MARCH; rebuild with -DSAFETYMAP_MARCH= for the "
         "compiler's default)";
}

}  // namespace safetymap
