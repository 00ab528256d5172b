// SM_DEMAND is on in every build, NDEBUG (the default RelWithDebInfo build) included: a failed
// condition aborts with the condition, file and line.
#include "core/common/demand.hpp"

#include <gtest/gtest.h>

#include <iostream>

namespace safetymap {
namespace {

int checked_index(int index, int size) {
  SM_DEMAND(index >= 0 && index < size);
  return index;
}

TEST(Demand, AHeldConditionPassesThrough) {
  EXPECT_EQ(checked_index(2, 3), 2);
}

TEST(Demand, AFailedConditionAbortsNamingItWhereverNdebugIsSet) {
#ifdef NDEBUG
  const bool release = true;
#else
  const bool release = false;
#endif
  std::cout << "NDEBUG " << (release ? "set" : "not set") << " in this build\n";
  EXPECT_DEATH(checked_index(3, 3),
               "demand_test.cpp:[0-9]+: SM_DEMAND\\(index >= 0 && index < size\\) failed");
}

}  // namespace
}  // namespace safetymap
