#include "cli/payload_output.hpp"

#include <algorithm>
#include <cmath>
#include <ostream>

#include "cli/result_json.hpp"
#include "cli/text_table.hpp"

namespace safetymap::client {

namespace pb = ::safetymap::v1;

std::string direction_label(const pb::Vec3& v, bool full) {
  const double c[3] = {v.x(), v.y(), v.z()};
  for (int i = 0; i < 3; ++i) {
    if (std::abs(std::abs(c[i]) - 1.0) < 1e-12 && c[(i + 1) % 3] == 0 && c[(i + 2) % 3] == 0) {
      return std::string(c[i] > 0 ? "+" : "-") + "xyz"[i];
    }
  }
  return table_number(v.x(), full) + "," + table_number(v.y(), full) + "," +
         table_number(v.z(), full);
}

std::vector<std::string> region_header(const std::vector<std::string>& regions) {
  std::vector<std::string> h;
  for (const std::string& r : regions) {
    h.push_back(r + "_safe_median_mps");
    h.push_back(r + "_binding");
    h.push_back(r + "_fraction_faster");
  }
  return h;
}

void region_cells(std::vector<std::string>& row, const std::vector<std::string>& names,
                  const google::protobuf::RepeatedPtrField<pb::RegionFigures>& regions, bool full) {
  for (const std::string& name : names) {
    const auto r = std::find_if(regions.begin(), regions.end(),
                                [&](const pb::RegionFigures& f) { return f.region() == name; });
    if (r == regions.end()) {
      row.insert(row.end(), {"-", "-", "-"});
      continue;
    }
    row.push_back(r->permitted() ? table_number(r->safe_velocity_mps().median(), full) : "refused");
    row.emplace_back(r->binding() == pb::BINDING_LIMIT_PRESSURE ? "pressure" : "force");
    row.push_back(table_number(r->fraction_faster(), full));
  }
}

void print_payload_table(const pb::UpdatePayloadResponse& response, bool velocities,
                         OutputFormat format, std::ostream& out) {
  if (format.json) {
    out << proto_json(response) << "\n";
    return;
  }
  const bool full = format.csv;
  std::vector<std::string> header = {"cuboid",      "direction",      "point",      "samples",
                                     "mass_min_kg", "mass_median_kg", "mass_max_kg"};
  if (velocities) {
    for (const char* h : {"omega_zero_median_mps", "omega_free_median_mps", "lever_arm_median_mps"})
      header.push_back(h);
  }
  // The regions of every point, in order of first appearance (a point's contact adds its own).
  std::vector<std::string> regions;
  if (response.cells_size() > 0) {
    for (const pb::PointFigures& point : response.cells(0).points()) {
      for (const pb::RegionFigures& r : point.regions()) {
        if (std::find(regions.begin(), regions.end(), r.region()) == regions.end())
          regions.push_back(r.region());
      }
    }
  }
  for (std::string& h : region_header(regions)) header.push_back(std::move(h));
  TextTable t(header);
  const auto& directions = response.map().params().directions();
  for (const pb::PayloadCell& cell : response.cells()) {
    for (const pb::PointFigures& point : cell.points()) {
      std::vector<std::string> row = {std::to_string(cell.cuboid_id()),
                                      direction_label(directions.Get(cell.direction()), full),
                                      point.name(),
                                      std::to_string(cell.count()),
                                      table_number(point.reflected_mass_kg().min(), full),
                                      table_number(point.reflected_mass_kg().median(), full),
                                      table_number(point.reflected_mass_kg().max(), full)};
      if (velocities) {
        row.push_back(table_number(point.omega_zero_mps().median(), full));
        row.push_back(table_number(point.omega_free_mps().median(), full));
        row.push_back(table_number(point.lever_arm_mps().median(), full));
      }
      region_cells(row, regions, point.regions(), full);
      t.row(std::move(row));
    }
  }
  t.print(out, full);
}

}  // namespace safetymap::client
