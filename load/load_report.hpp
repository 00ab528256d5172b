#pragma once
// safetymap-load's report: a human table or one JSON object (keys in docs/load.md).
#include <string>

#include "load/load_options.hpp"
#include "load/load_runner.hpp"

namespace safetymap::load {

std::string report_table(const LoadOptions& options, const RunResult& result);
std::string report_json(const LoadOptions& options, const RunResult& result);

}  // namespace safetymap::load
