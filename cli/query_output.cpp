#include "cli/query_output.hpp"

#include <algorithm>
#include <ostream>

#include "cli/result_json.hpp"

namespace safetymap::client {
namespace {

// The table's regions: the request's, then each point's contact region not among them.
std::vector<std::string> table_regions(const engine::QueryRequest& request) {
  std::vector<std::string> regions = request.iso.regions;
  const auto add = [&](const std::optional<PressureContact>& contact) {
    regions = compared_regions(regions, contact);
  };
  for (const PointOfInterest& p : request.points) add(p.contact);
  if (request.payload && request.payload->shape) add(request.payload->leading_contact);
  return regions;
}

std::vector<std::string> query_header(const std::vector<std::string>& regions) {
  std::vector<std::string> header = {"index", "point", "reflected_mass_kg", "omega_zero_mps",
                                     "omega_free_mps"};
  for (const std::string& region : regions) {
    header.push_back(region + "_safe_velocity_mps");
    header.push_back(region + "_binding");
    header.push_back(region + "_robot_faster");
  }
  return header;
}

// A reflected mass for people and CSV: the number, or the one word for a direction the point
// cannot move in (JSON: null with "direction_reachable": false).
std::string mass_cell(const ReflectedMass& mass, bool exact) {
  return mass.reachable ? table_number(mass.mass_kg, exact) : std::string(kUnreachableWord);
}

// The comparison with each region, for people: "  tip chest: safe velocity 0.3 m/s".
void print_regions(std::ostream& out, const std::string& point, const engine::PointVelocities& v) {
  for (const engine::RegionVelocity& r : v.regions) {
    out << "  " << point << " " << r.region << ": ";
    if (!r.limit.permitted) {
      out << "contact not permitted\n";
      continue;
    }
    out << "safe velocity " << table_number(r.limit.v_max_m_per_s, false) << " m/s ("
        << to_string(r.limit.binding) << " limit, " << table_number(r.limit.force_limit_n, false)
        << " N)" << (r.robot_faster ? " (robot is faster: slow down)" : "") << "\n";
  }
}

void add_rows(TextTable& table, const std::vector<std::string>& regions, std::size_t index,
              const engine::QueryRequest& request, const engine::QueryResult& result, bool exact) {
  const auto row = [&](const std::string& point, const ReflectedMass& mass,
                       const engine::PointVelocities& v) {
    std::vector<std::string> cells = {std::to_string(index), point, mass_cell(mass, exact),
                                      table_number(v.modes.omega_zero.velocity_mps, exact),
                                      table_number(v.modes.omega_free.velocity_mps, exact)};
    for (const std::string& region : regions) {
      const auto r =
          std::find_if(v.regions.begin(), v.regions.end(),
                       [&](const engine::RegionVelocity& c) { return c.region == region; });
      if (r == v.regions.end()) {  // another point's contact region
        cells.insert(cells.end(), {"-", "-", "-"});
        continue;
      }
      cells.push_back(r->limit.permitted ? table_number(r->limit.v_max_m_per_s, exact)
                                         : "not permitted");
      cells.emplace_back(to_string(r->limit.binding));
      cells.push_back(r->robot_faster ? "yes" : "no");
    }
    table.row(std::move(cells));
  };
  row("tip", result.tip_mass, result.tip);
  for (std::size_t p = 0; p < result.points.size(); ++p) {
    row(request.points[p].name, result.point_mass[p], result.points[p]);
  }
  if (result.leading) {
    row(std::string(kLeadingPointName), result.leading->mass, result.leading->velocities);
  }
}

}  // namespace

QueryOutput::QueryOutput(std::ostream& out, OutputFormat format,
                         const engine::QueryRequest& request, std::size_t configurations)
    : out_(out), format_(format), request_(request), regions_(table_regions(request)) {
  if (format_.csv || (!format_.json && configurations > 1)) table_.emplace(query_header(regions_));
}

void QueryOutput::add(std::size_t index, const Eigen::Ref<const VecX>& q,
                      const engine::QueryResult& result) {
  if (table_) {
    add_rows(*table_, regions_, index, request_, result, format_.csv);
  } else if (format_.json) {
    out_ << query_json(q, request_, result) << "\n";
  } else {
    out_ << "reflected mass at tip (kg): ";
    if (result.tip_mass.reachable) {
      out_ << result.tip_mass.mass_kg;
    } else {
      out_ << kUnreachableWord;
    }
    out_ << "  max velocity omega_zero / omega_free (m/s): "
         << result.tip.modes.omega_zero.velocity_mps << " / "
         << result.tip.modes.omega_free.velocity_mps << "\n";
    if (q.size() < 6 && result.tip.modes.omega_zero.status == VelocityStatus::kUnreachable) {
      out_ << "  omega_zero: with " << q.size()
           << " joints the tip's angular velocity cannot be held at zero while it moves along u "
              "(that needs 6 joints in general); omega_free lets it turn\n";
    }
    print_regions(out_, "tip", result.tip);
    for (std::size_t p = 0; p < result.points.size(); ++p) {
      print_regions(out_, request_.points[p].name, result.points[p]);
    }
    if (result.leading) {
      const Vec3& p = result.leading->p_EP;
      out_ << "leading point of the payload (m, tip axes): " << table_number(p.x(), false) << ", "
           << table_number(p.y(), false) << ", " << table_number(p.z(), false)
           << "  reflected mass (kg): " << mass_cell(result.leading->mass, false)
           << "  omega_free (m/s): "
           << table_number(result.leading->velocities.modes.omega_free.velocity_mps, false) << "\n";
      print_regions(out_, std::string(kLeadingPointName), result.leading->velocities);
    }
  }
}

void QueryOutput::finish() {
  if (table_) table_->print(out_, format_.csv);
  table_.reset();
}

}  // namespace safetymap::client
