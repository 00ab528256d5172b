#include "cli/table_output.hpp"

#include <filesystem>
#include <fstream>

#include "core/common/error.hpp"

namespace safetymap::client {

void write_table_output(std::ostream& out, const exporting::Table& table, exporting::Format format,
                        const std::optional<std::string>& path) {
  if (!path) {
    exporting::write(out, table, format);
    return;
  }
  const std::string partial = *path + ".partial";
  try {
    std::ofstream file(partial, std::ios::binary | std::ios::trunc);
    if (!file) throw InvalidInput("--out: cannot write '" + partial + "'");
    exporting::write(file, table, format);
    file.close();
    if (!file) throw InvalidInput("--out: writing '" + partial + "' failed");
    std::filesystem::rename(partial, *path);
  } catch (...) {
    std::error_code ignored;
    std::filesystem::remove(partial, ignored);
    throw;
  }
}

}  // namespace safetymap::client
