#include "cli/text_table.hpp"

#include <algorithm>
#include <ostream>

#include "core/common/number_text.hpp"
#include "export/csv_json.hpp"

namespace safetymap::client {

void TextTable::print(std::ostream& out, bool csv) const {
  if (csv) {
    for (const auto& r : rows_) exporting::write_csv_record(out, r);
    return;
  }
  std::vector<std::size_t> width;
  for (const auto& r : rows_) {
    width.resize(std::max(width.size(), r.size()));
    for (std::size_t i = 0; i < r.size(); ++i) width[i] = std::max(width[i], r[i].size());
  }
  for (const auto& r : rows_) {
    std::string line;
    for (std::size_t i = 0; i < r.size(); ++i) {
      line += r[i];
      if (i + 1 < r.size()) line += std::string(width[i] - r[i].size() + 2, ' ');
    }
    out << line << "\n";
  }
}

std::string table_number(double value, bool exact) {
  return number_text(value, exact ? 17 : 4);
}

}  // namespace safetymap::client
