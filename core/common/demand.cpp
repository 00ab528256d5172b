#include "core/common/demand.hpp"

#include <cstdio>
#include <cstdlib>

namespace safetymap::internal {

void demand_failed(const char* condition, const char* file, int line) {
  std::fprintf(stderr, "%s:%d: SM_DEMAND(%s) failed: a bug in safetymap, please report it\n", file,
               line, condition);
  std::fflush(stderr);
  std::abort();
}

}  // namespace safetymap::internal
