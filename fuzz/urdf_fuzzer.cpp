// libFuzzer target: bytes -> the URDF loader with default options. A clear InvalidInput is the
// expected answer to bad text; any other exception, crash or sanitizer report is a finding.
#include <cstddef>
#include <cstdint>
#include <string>

#include "core/common/error.hpp"
#include "core/model/urdf_loader.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string urdf(reinterpret_cast<const char*>(data), size);
  try {
    const safetymap::Model model = safetymap::load_urdf_string(urdf);
    (void)model;
  } catch (const safetymap::InvalidInput&) {
  }
  return 0;
}
