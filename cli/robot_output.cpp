#include "cli/robot_output.hpp"

#include "cli/text_table.hpp"

namespace safetymap::client {

void print_joints(const google::protobuf::RepeatedPtrField<::safetymap::v1::Joint>& joints,
                  std::ostream& out, bool csv) {
  TextTable table({"joint", "type", "lower_rad", "upper_rad", "velocity_limit_radps",
                   "armature_kgm2", "acceleration_limit_radps2"});
  for (const ::safetymap::v1::Joint& j : joints) {
    table.row({j.name(),
               j.prismatic()    ? "prismatic"
               : j.continuous() ? "continuous"
                                : "revolute",
               table_number(j.lower_limit_rad(), csv), table_number(j.upper_limit_rad(), csv),
               table_number(j.velocity_limit_radps(), csv), table_number(j.armature_kgm2(), csv),
               table_number(j.acceleration_limit_radps2(), csv)});
  }
  table.print(out, csv);
}

}  // namespace safetymap::client
