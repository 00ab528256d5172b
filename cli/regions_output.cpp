#include "cli/regions_output.hpp"

#include <ostream>
#include <string>

#include "cli/result_json.hpp"
#include "cli/text_table.hpp"

namespace safetymap::client {

void print_body_regions(const ::safetymap::v1::ListBodyRegionsResponse& reply, OutputFormat format,
                        std::ostream& out) {
  if (format.json) {
    out << proto_json(reply) << "\n";
    return;
  }
  TextTable t({"region", "title", "quasi_static_max_force_n", "transient_max_force_n",
               "spring_constant_n_per_mm", "effective_mass_kg", "locations"});
  for (const ::safetymap::v1::BodyRegionInfo& r : reply.regions()) {
    std::string locations;
    for (const ::safetymap::v1::BodyLocationInfo& l : r.locations())
      locations += (locations.empty() ? "" : " ") + l.name();
    t.row({r.name(), r.title(), table_number(r.quasi_static_max_force_n(), format.csv),
           r.transient_permitted() ? table_number(r.transient_max_force_n(), format.csv) : "none",
           table_number(r.spring_constant_n_per_mm(), format.csv),
           table_number(r.effective_mass_kg(), format.csv), locations});
  }
  t.print(out, format.csv);
}

}  // namespace safetymap::client
