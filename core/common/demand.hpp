#pragma once
// SM_DEMAND(condition): a check that is always on, in every build (NDEBUG too), for conditions
// whose failure would read or write out of bounds. A failure prints the condition, file and line
// to stderr and aborts: it is a bug in the project, never bad input (bad input gets an
// InvalidInput naming the field). Use assert() for checks too costly to keep in a release.

namespace safetymap::internal {

[[noreturn]] void demand_failed(const char* condition, const char* file, int line);

}  // namespace safetymap::internal

#define SM_DEMAND(condition)                                                \
  do {                                                                      \
    if (!(condition)) [[unlikely]]                                          \
      ::safetymap::internal::demand_failed(#condition, __FILE__, __LINE__); \
  } while (false)
