#pragma once
// The CLI's one table writer (local and remote commands): aligned text for people, or CSV
// (export/csv_json.hpp: RFC 4180, CRLF) for scripts.
#include <iosfwd>
#include <string>
#include <vector>

namespace safetymap::client {

class TextTable {
 public:
  /// Column names carry their units (e.g. mass_median_kg); they are never shortened.
  explicit TextTable(std::vector<std::string> header) { rows_.push_back(std::move(header)); }
  void row(std::vector<std::string> cells) { rows_.push_back(std::move(cells)); }
  bool empty() const { return rows_.size() == 1; }

  /// Text: every column as wide as its widest cell or header, two spaces apart, no trailing
  /// spaces. CSV: one record per row through exporting::write_csv_record.
  void print(std::ostream& out, bool csv) const;

 private:
  std::vector<std::vector<std::string>> rows_;
};

/// A number for a table cell: 4 significant digits for people, 17 (exact) for CSV.
std::string table_number(double value, bool exact);

/// The one word every command prints, and CSV holds, for a direction the point cannot move in
/// (a reflected mass of infinity); JSON has null and "direction_reachable": false.
inline constexpr const char* kUnreachableWord = "unreachable";

}  // namespace safetymap::client
