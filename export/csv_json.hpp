#pragma once
// CSV (RFC 4180) and JSON exports of a payload-free Safety Map and of a payload query.
// Column lists: docs/exports.md. Numbers are written in the shortest form that parses back to
// the same double (number_text); non-finite numbers become an empty CSV field or a JSON null.
#include <cstdint>
#include <functional>
#include <iosfwd>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "core/refine/refine.hpp"
#include "core/safety_map/payload_map.hpp"

namespace safetymap {
class Model;
}

namespace safetymap::exporting {

enum class Format { kCsv, kJson };

/// One cell: null (empty CSV field, JSON null), boolean, integer, number or text.
using Value = std::variant<std::monostate, bool, std::int64_t, double, std::string>;

/// A table whose rows are produced on demand, so that a map of millions of samples is streamed
/// and never held as cells. `row(i, out)` fills `out` with columns.size() values.
/// The tables below keep a pointer to their map (and result): those must outlive the table.
struct Table {
  std::string name;
  std::vector<std::string> columns;
  std::int64_t rows = 0;
  std::function<void(std::int64_t row, std::vector<Value>& out)> row;
};

/// One row per cuboid x direction of the payload-free map: cuboid, bounds, direction, count,
/// Stats of reflected mass, omega_zero and omega_free, and for every region of `iso` (none by
/// default) the map's ISO/TS 15066 figures (robot velocity omega_free, map_iso_summaries).
/// With a refinement: a `refined` column and the refined extremes (null for cells not refined),
/// and the region figures of refined cells use them (RegionSummary::refined).
Table cuboid_summary_table(const SafetyMap& map, const IsoOptions& iso = {},
                           const MapRefinement* refinement = nullptr);

/// One row per sample x direction: sample, cuboid, q, tip position, direction, reflected mass,
/// omega_zero, omega_free. With a model the joint columns carry units (q0_rad, q2_m), without
/// they are named q0, q1, ... Throws InvalidInput if the model's dof differs from the map's.
Table sample_table(const SafetyMap& map, const Model* model = nullptr);

/// One sample x direction, for a `sample_table` row: the one row layout, shared with the
/// clients that rebuild the table from ExportSamples blocks.
struct SampleRow {
  std::int64_t sample = 0;
  std::int32_t cuboid_id = 0;
  const double* q = nullptr;  // dof values
  int dof = 0;
  Vec3 p_WE = Vec3::Zero();  // tip position, base axes
  int direction_index = 0;
  Vec3 u = Vec3::Zero();
  double reflected_mass_kg = 0, omega_zero_mps = 0, omega_free_mps = 0;
};
/// Appends the row's values in sample_table's column order.
void append_sample_row(const SampleRow& row, std::vector<Value>& out);

/// One row per cell x point (the tip, then each point of interest) of a payload query, with
/// the ISO region figures. The map is the one the result was computed on (bounds, directions).
/// Throws InvalidInput for a cell whose cuboid or direction the map does not have.
Table payload_table(const SafetyMap& map, const PayloadMapResult& result);

/// CSV: a header line, then one record per row, CRLF line ends, fields quoted when they hold a
/// comma, quote, CR or LF. JSON: {"table": name, "columns": [...], "rows": [[...], ...]}.
void write(std::ostream& out, const Table& table, Format format);
std::string to_string(const Table& table, Format format);

/// `text` as an RFC 4180 field: unchanged, or quoted with inner quotes doubled.
std::string csv_field(std::string_view text);
/// One CSV record: the fields (csv_field), comma-separated, then CRLF. Every CSV the project
/// writes (exports, the CLI's --csv) is written through this.
void write_csv_record(std::ostream& out, const std::vector<std::string>& fields);

}  // namespace safetymap::exporting
