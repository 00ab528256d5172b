#include "export/csv_json.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <ostream>
#include <sstream>
#include <stdexcept>

#include "core/common/error.hpp"
#include "core/common/json.hpp"
#include "core/common/number_text.hpp"
#include "core/model/model.hpp"

namespace safetymap::exporting {
namespace {

constexpr const char* kStatNames[] = {"min", "p05", "median", "p95", "max"};

void add_stats_columns(std::vector<std::string>& columns, const std::string& figure) {
  for (const char* s : kStatNames) columns.push_back(figure + "_" + s);
}

void add_stats(std::vector<Value>& out, const Stats& s) {
  for (double v : {s.min, s.p05, s.median, s.p95, s.max}) out.emplace_back(v);
}

void add_nulls(std::vector<Value>& out, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) out.emplace_back(std::monostate{});
}

// Cuboid and direction blocks shared by the summary and payload tables.
void add_cuboid_columns(std::vector<std::string>& columns) {
  for (const char* c :
       {"cuboid_id", "ix", "iy", "iz", "min_x_m", "min_y_m", "min_z_m", "max_x_m", "max_y_m",
        "max_z_m", "direction_index", "direction_x", "direction_y", "direction_z", "count"}) {
    columns.emplace_back(c);
  }
}

void add_cuboid(std::vector<Value>& out, const SafetyMap& map, int c, int d, std::int64_t count) {
  const Cuboid& cuboid = map.cuboids[static_cast<std::size_t>(c)];
  out.emplace_back(std::int64_t{c});
  for (int i = 0; i < 3; ++i) out.emplace_back(std::int64_t{cuboid.index[i]});
  for (int i = 0; i < 3; ++i) out.emplace_back(cuboid.bounds.min()[i]);
  for (int i = 0; i < 3; ++i) out.emplace_back(cuboid.bounds.max()[i]);
  out.emplace_back(std::int64_t{d});
  const Vec3& u = map.params.directions[static_cast<std::size_t>(d)];
  for (int i = 0; i < 3; ++i) out.emplace_back(u[i]);
  out.emplace_back(count);
}

// ISO block: per region, permitted, the binding limit (force or pressure), fraction faster,
// safe and allowed velocity min/median/max.
constexpr std::size_t kRegionColumns = 9;

void add_region_columns(std::vector<std::string>& columns, const std::string& region) {
  columns.push_back(region + "_permitted");
  columns.push_back(region + "_binding");
  columns.push_back(region + "_fraction_faster");
  for (const char* figure : {"_safe_velocity_mps_", "_allowed_velocity_mps_"}) {
    for (const char* s : {"min", "median", "max"}) columns.push_back(region + figure + s);
  }
}

void add_region(std::vector<Value>& out, const RegionSummary& r) {
  out.emplace_back(r.permitted);
  out.emplace_back(std::string(to_string(r.binding)));
  out.emplace_back(r.fraction_faster);
  for (const Stats* s : {&r.safe_velocity_mps, &r.allowed_velocity_mps}) {
    for (double v : {s->min, s->median, s->max}) out.emplace_back(v);
  }
}

// A CSV field: null and non-finite numbers empty, numbers shortest (number_text).
std::string csv_value(const Value& v) {
  switch (v.index()) {
    case 0:
      return "";
    case 1:
      return std::get<bool>(v) ? "true" : "false";
    case 2:
      return std::to_string(std::get<std::int64_t>(v));
    case 3: {
      const double x = std::get<double>(v);
      return std::isfinite(x) ? number_text(x) : "";
    }
    default:
      return csv_field(std::get<std::string>(v));
  }
}

void json_value(JsonWriter& json, const Value& v) {
  switch (v.index()) {
    case 0:
      json.null();
      break;
    case 1:
      json.value(std::get<bool>(v));
      break;
    case 2:
      json.value(std::get<std::int64_t>(v));
      break;
    case 3:
      json.value(std::get<double>(v));  // non-finite: null
      break;
    default:
      json.value(std::get<std::string>(v));
  }
}

}  // namespace

std::string csv_field(std::string_view text) {
  if (text.find_first_of(",\"\r\n") == std::string_view::npos) return std::string(text);
  std::string out = "\"";
  for (char c : text) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + '"';
}

void write_csv_record(std::ostream& out, const std::vector<std::string>& fields) {
  for (std::size_t c = 0; c < fields.size(); ++c) out << (c ? "," : "") << csv_field(fields[c]);
  out << "\r\n";
}

Table cuboid_summary_table(const SafetyMap& map, const IsoOptions& iso,
                           const MapRefinement* refinement) {
  for (const std::string& r : iso.regions) body_region(r);  // validates names
  Table t;
  t.name = "cuboid_summaries";
  add_cuboid_columns(t.columns);
  for (const char* f : {"reflected_mass_kg", "omega_zero_mps", "omega_free_mps"}) {
    add_stats_columns(t.columns, f);
  }
  if (refinement) {
    for (const char* c :
         {"refined", "reflected_mass_kg_refined_min", "reflected_mass_kg_refined_max",
          "omega_zero_mps_refined_max", "omega_free_mps_refined_max"}) {
      t.columns.emplace_back(c);
    }
  }
  for (const std::string& r : iso.regions) add_region_columns(t.columns, r);
  const int D = map.num_directions();
  t.rows = static_cast<std::int64_t>(map.cuboids.size()) * D;
  t.row = [&map, iso, D, refinement](std::int64_t i, std::vector<Value>& out) {
    const int c = static_cast<int>(i / D), d = static_cast<int>(i % D);
    const DirectionSummary& s = map.summaries[static_cast<std::size_t>(i)];
    add_cuboid(out, map, c, d, s.count);
    add_stats(out, s.reflected_mass_kg);
    add_stats(out, s.omega_zero_mps);
    add_stats(out, s.omega_free_mps);
    const CuboidRefinement* cell = refinement ? find_cell(*refinement, c, d) : nullptr;
    if (refinement) {
      out.emplace_back(cell != nullptr);
      if (cell) {
        for (double v : {cell->mass_min.refined, cell->mass_max.refined,
                         cell->omega_zero_max.refined, cell->omega_free_max.refined}) {
          out.emplace_back(v);
        }
      } else {
        for (int k = 0; k < 4; ++k) out.emplace_back(std::monostate{});
      }
    }
    if (iso.regions.empty()) return;
    for (const RegionSummary& r : map_iso_summaries(map, c, d, iso, cell)) add_region(out, r);
  };
  return t;
}

Table sample_table(const SafetyMap& map, const Model* model) {
  if (model && model->dof() != map.dof) {
    throw InvalidInput("the map has " + std::to_string(map.dof) + " joints but the robot has " +
                       std::to_string(model->dof()));
  }
  Table t;
  t.name = "samples";
  t.columns = {"sample", "cuboid_id"};
  for (int j = 0; j < map.dof; ++j) {
    std::string name = "q" + std::to_string(j);
    if (model) name += model->dof_at(j).type == JointType::kPrismatic ? "_m" : "_rad";
    t.columns.push_back(name);
  }
  for (const char* c :
       {"tip_x_m", "tip_y_m", "tip_z_m", "direction_index", "direction_x", "direction_y",
        "direction_z", "reflected_mass_kg", "omega_zero_mps", "omega_free_mps"}) {
    t.columns.emplace_back(c);
  }
  const int D = map.num_directions();
  t.rows = map.size() * D;
  t.row = [&map, D](std::int64_t i, std::vector<Value>& out) {
    const std::int64_t k = i / D;
    const int d = static_cast<int>(i % D);
    const std::size_t ks = static_cast<std::size_t>(k), at = static_cast<std::size_t>(i);
    append_sample_row(
        {k, map.cuboid[ks], map.q.data() + ks * static_cast<std::size_t>(map.dof), map.dof,
         map.X_WE[ks].p, d, map.params.directions[static_cast<std::size_t>(d)],
         map.reflected_mass_kg[at], map.omega_zero_mps[at], map.omega_free_mps[at]},
        out);
  };
  return t;
}

void append_sample_row(const SampleRow& row, std::vector<Value>& out) {
  out.emplace_back(row.sample);
  out.emplace_back(std::int64_t{row.cuboid_id});
  for (int j = 0; j < row.dof; ++j) out.emplace_back(row.q[j]);
  for (int j = 0; j < 3; ++j) out.emplace_back(row.p_WE[j]);
  out.emplace_back(std::int64_t{row.direction_index});
  for (int j = 0; j < 3; ++j) out.emplace_back(row.u[j]);
  out.emplace_back(row.reflected_mass_kg);
  out.emplace_back(row.omega_zero_mps);
  out.emplace_back(row.omega_free_mps);
}

Table payload_table(const SafetyMap& map, const PayloadMapResult& result) {
  // Rows: every (cell, point); the regions of every point, in the order they first appear (a
  // point's contact may add its region).
  struct Ref {
    std::uint32_t cell, point;
  };
  auto refs = std::make_shared<std::vector<Ref>>();
  std::vector<std::string> regions;
  for (std::size_t c = 0; c < result.cells.size(); ++c) {
    const PayloadCell& cell = result.cells[c];
    if (cell.cuboid < 0 || cell.cuboid >= static_cast<int>(map.cuboids.size()) ||
        cell.direction < 0 || cell.direction >= map.num_directions()) {
      throw InvalidInput("payload cell " + std::to_string(c) + " (cuboid " +
                         std::to_string(cell.cuboid) + ", direction " +
                         std::to_string(cell.direction) + ") is not in the map");
    }
    for (std::size_t p = 0; p < cell.points.size(); ++p) {
      refs->push_back({static_cast<std::uint32_t>(c), static_cast<std::uint32_t>(p)});
      if (c == 0) {
        for (const RegionSummary& r : cell.points[p].regions) {
          if (std::find(regions.begin(), regions.end(), r.region) == regions.end())
            regions.push_back(r.region);
        }
      }
    }
  }
  Table t;
  t.name = "payload_result";
  add_cuboid_columns(t.columns);
  t.columns.emplace_back("point");
  t.columns.emplace_back("has_velocities");
  for (const char* f : {"reflected_mass_kg", "omega_zero_mps", "omega_free_mps", "lever_arm_mps"}) {
    add_stats_columns(t.columns, f);
  }
  for (const std::string& r : regions) add_region_columns(t.columns, r);
  t.rows = static_cast<std::int64_t>(refs->size());
  t.row = [&map, &result, refs, regions](std::int64_t i, std::vector<Value>& out) {
    const Ref ref = (*refs)[static_cast<std::size_t>(i)];
    const PayloadCell& cell = result.cells[ref.cell];
    const PointSummary& p = cell.points[ref.point];
    add_cuboid(out, map, cell.cuboid, cell.direction, cell.count);
    out.emplace_back(p.name);
    out.emplace_back(p.has_velocities);
    add_stats(out, p.reflected_mass_kg);
    for (const Stats* s : {&p.omega_zero_mps, &p.omega_free_mps, &p.lever_arm_mps}) {
      if (p.has_velocities) {
        add_stats(out, *s);
      } else {
        add_nulls(out, 5);
      }
    }
    for (const std::string& name : regions) {
      const RegionSummary* found = nullptr;
      for (const RegionSummary& r : p.regions) {
        if (r.region == name) found = &r;
      }
      if (found) {
        add_region(out, *found);
      } else {
        add_nulls(out, kRegionColumns);
      }
    }
  };
  return t;
}

void write(std::ostream& out, const Table& table, Format format) {
  const std::size_t n = table.columns.size();
  std::vector<Value> row;
  row.reserve(n);
  auto next_row = [&](std::int64_t i) {
    row.clear();
    table.row(i, row);
    if (row.size() != n) {
      throw std::logic_error("table " + table.name + " row " + std::to_string(i) + " has " +
                             std::to_string(row.size()) + " values for " + std::to_string(n) +
                             " columns");
    }
  };
  if (format == Format::kCsv) {
    write_csv_record(out, table.columns);
    std::string line;
    for (std::int64_t i = 0; i < table.rows; ++i) {
      next_row(i);
      line.clear();
      for (std::size_t c = 0; c < n; ++c) line += (c ? "," : "") + csv_value(row[c]);
      out << line << "\r\n";
    }
    return;
  }
  JsonWriter json(0);  // shortest numbers, as in the CSV
  json.begin_object().key("table").value(table.name).line_break().key("columns").begin_array();
  for (const std::string& column : table.columns) json.value(column);
  json.end_array().line_break().key("rows").begin_array();
  for (std::int64_t i = 0; i < table.rows; ++i) {
    next_row(i);
    json.line_break().begin_array();
    for (const Value& v : row) json_value(json, v);
    json.end_array();
    out << json.take();
  }
  json.line_break().end_array().end_object();
  out << json.take() << "\n";
}

std::string to_string(const Table& table, Format format) {
  std::ostringstream out;
  write(out, table, format);
  return out.str();
}

}  // namespace safetymap::exporting
