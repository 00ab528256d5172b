#pragma once
// `safetymap map --view` and `safetymap local map --view`: the view's flags into a GetMap
// request, and its reply as CSV (one row per cell holding a cuboid), the same bytes locally and
// remotely.
#include <iosfwd>
#include <vector>

#include "cli/flags/cli_args.hpp"
#include "safetymap/v1/safetymap.pb.h"

namespace safetymap::client {

/// --view, --statistic, --axis, --layer, --extreme.
std::vector<FlagSpec> view_flags();

/// Sets request.view from the flags when --view is given; throws UsageError naming the flag.
void add_view(const Args& args, ::safetymap::v1::GetMapRequest& request);

/// The cells holding a cuboid: their indices, centres, value and cuboid (and direction).
void print_view_csv(const ::safetymap::v1::GetMapRequest& request,
                    const ::safetymap::v1::GetMapResponse& response, std::ostream& out);

}  // namespace safetymap::client
