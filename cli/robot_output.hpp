#pragma once
// A robot's joints as a table, for `robots --robot` (from GetRobot) and `local inspect --joints`
// (from the loaded model, through the server's conversion), so both print the same columns.
#include <google/protobuf/repeated_ptr_field.h>

#include <iosfwd>

#include "safetymap/v1/safetymap.pb.h"

namespace safetymap::client {

/// joint, type, limits, velocity limit, armature and acceleration limit (0: none given; the
/// last column, so that scripts reading the earlier ones by position still read them).
void print_joints(const google::protobuf::RepeatedPtrField<::safetymap::v1::Joint>& joints,
                  std::ostream& out, bool csv);

}  // namespace safetymap::client
