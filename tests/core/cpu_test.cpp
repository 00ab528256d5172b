// The instruction-set guard of main(): the machine running the tests runs the build.
#include "core/common/cpu.hpp"

#include <gtest/gtest.h>

namespace safetymap {
namespace {

TEST(CpuFeatures, ThisMachineHasEveryExtensionTheBuildUses) {
  EXPECT_EQ(missing_cpu_features(), "");
  EXPECT_EQ(unsupported_cpu_message("safetymapd"), "");
}

}  // namespace
}  // namespace safetymap
