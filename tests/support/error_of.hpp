#pragma once
// The message of the InvalidInput a call throws, for tests of error messages.
#include <gtest/gtest.h>

#include <string>

#include "core/common/error.hpp"

namespace safetymap::testing {

/// Runs f, expects InvalidInput, and returns its message (a test failure if none is thrown).
template <typename F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const InvalidInput& e) {
    return e.what();
  }
  ADD_FAILURE() << "no InvalidInput thrown";
  return {};
}

}  // namespace safetymap::testing
