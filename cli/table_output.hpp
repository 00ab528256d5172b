#pragma once
// Writing an export table (CSV or JSON, export/csv_json.hpp) for the local and remote `samples`
// commands: to stdout, or to a file that appears only when it is complete.
#include <iosfwd>
#include <optional>
#include <string>

#include "export/csv_json.hpp"

namespace safetymap::client {

/// Writes `table` to `out`, or with `path` to `path`.partial renamed to `path` once every row is
/// written; a failure (an exception from a row, a full disk) removes the partial file and
/// leaves an existing `path` as it was.
void write_table_output(std::ostream& out, const exporting::Table& table, exporting::Format format,
                        const std::optional<std::string>& path);

}  // namespace safetymap::client
