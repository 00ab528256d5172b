#pragma once
// Whether this translation unit is built with AddressSanitizer (clang or GCC). Tests that need a
// call to last "about a second" scale their work down by this, since instrumented code runs
// about 10-30x slower.
namespace safetymap::testing {

#if defined(__SANITIZE_ADDRESS__)
inline constexpr bool kAddressSanitizedBuild = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
inline constexpr bool kAddressSanitizedBuild = true;
#else
inline constexpr bool kAddressSanitizedBuild = false;
#endif
#else
inline constexpr bool kAddressSanitizedBuild = false;
#endif

}  // namespace safetymap::testing
