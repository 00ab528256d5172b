#include "client/query_output.hpp"

#include <ostream>

#include "client/result_json.hpp"

namespace safetymap::client {
namespace {

std::vector<std::string> query_header(const IsoOptions& iso) {
  std::vector<std::string> header = {"index", "point", "reflected_mass_kg", "omega_zero_mps",
                                     "omega_free_mps"};
  for (const std::string& region : iso.regions) {
    header.push_back(region + "_safe_velocity_mps");
    header.push_back(region + "_robot_faster");
  }
  return header;
}

// The comparison with each region, for people: "  tip chest: safe velocity 0.3 m/s".
void print_regions(std::ostream& out, const std::string& point, const engine::PointVelocities& v) {
  for (const engine::RegionVelocity& r : v.regions) {
    out << "  " << point << " " << r.region << ": ";
    if (!r.limit.permitted) {
      out << "contact not permitted\n";
      continue;
    }
    out << "safe velocity " << table_number(r.limit.v_max_m_per_s, false) << " m/s"
        << (r.robot_faster ? " (robot is faster: slow down)" : "") << "\n";
  }
}

void add_rows(TextTable& table, std::size_t index, const engine::QueryRequest& request,
              const engine::QueryResult& result, bool exact) {
  const auto row = [&](const std::string& point, const ReflectedMass& mass,
                       const engine::PointVelocities& v) {
    std::vector<std::string> cells = {std::to_string(index), point,
                                      table_number(mass.mass_kg, exact),
                                      table_number(v.modes.omega_zero.velocity_mps, exact),
                                      table_number(v.modes.omega_free.velocity_mps, exact)};
    for (const engine::RegionVelocity& r : v.regions) {
      cells.push_back(r.limit.permitted ? table_number(r.limit.v_max_m_per_s, exact)
                                        : "not permitted");
      cells.push_back(r.robot_faster ? "yes" : "no");
    }
    table.row(std::move(cells));
  };
  row("tip", result.tip_mass, result.tip);
  for (std::size_t p = 0; p < result.points.size(); ++p) {
    row(request.points[p].name, result.point_mass[p], result.points[p]);
  }
}

}  // namespace

QueryOutput::QueryOutput(std::ostream& out, OutputFormat format,
                         const engine::QueryRequest& request, std::size_t configurations)
    : out_(out), format_(format), request_(request) {
  if (format_.csv || (!format_.json && configurations > 1))
    table_.emplace(query_header(request.iso));
}

void QueryOutput::add(std::size_t index, const Eigen::Ref<const VecX>& q,
                      const engine::QueryResult& result) {
  if (table_) {
    add_rows(*table_, index, request_, result, format_.csv);
  } else if (format_.json) {
    out_ << query_json(q, request_, result) << "\n";
  } else {
    out_ << "reflected mass at tip (kg): " << result.tip_mass.mass_kg
         << "  max velocity omega_zero / omega_free (m/s): "
         << result.tip.modes.omega_zero.velocity_mps << " / "
         << result.tip.modes.omega_free.velocity_mps << "\n";
    print_regions(out_, "tip", result.tip);
    for (std::size_t p = 0; p < result.points.size(); ++p) {
      print_regions(out_, request_.points[p].name, result.points[p]);
    }
  }
}

void QueryOutput::finish() {
  if (table_) table_->print(out_, format_.csv);
  table_.reset();
}

}  // namespace safetymap::client
