#pragma once
// The ISO/TS 15066 body regions as a table, for `regions` (from ListBodyRegions) and `local
// regions` (core's table through the server's conversion), so both print the same bytes.
#include <iosfwd>

#include "cli/flags/shared_flags.hpp"
#include "safetymap/v1/safetymap.pb.h"

namespace safetymap::client {

/// --json: the reply as proto3 JSON; otherwise one row per region: its name, title, force limits
/// for both contact types ("none" where transient contact is not permitted), k, m_H and the names
/// of its body locations.
void print_body_regions(const ::safetymap::v1::ListBodyRegionsResponse& reply, OutputFormat format,
                        std::ostream& out);

}  // namespace safetymap::client
