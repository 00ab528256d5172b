#include "engine/robot_source.hpp"

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include "core/common/error.hpp"
#include "core/common/json.hpp"

namespace safetymap::engine {

std::map<std::string, double> read_joint_values_json(const std::string& path) {
  std::ifstream file(path);
  if (!file) throw InvalidInput("cannot read '" + path + "'");
  std::ostringstream buffer;
  buffer << file.rdbuf();
  return parse_joint_values_json(buffer.str(), "'" + path + "'");
}

std::map<std::string, double> parse_joint_values_json(const std::string& text,
                                                      const std::string& where) {
  const std::string expected = " (expected a flat JSON object of joint names to numbers)";
  Json doc;
  try {
    doc = parse_json(text, where);
  } catch (const InvalidInput& e) {
    throw InvalidInput(e.what() + expected);
  }
  if (!doc.is_object()) throw InvalidInput(where + ": not an object" + expected);
  std::map<std::string, double> values;
  for (const auto& [name, value] : doc.items()) {
    if (!value.is_number()) {
      throw InvalidInput(where + ": '" + name + "' is " + value.dump() + ", not a number" +
                         expected);
    }
    values[name] = value.get<double>();
  }
  return values;
}

std::string shipped_robots_dir() {
  if (const char* dir = std::getenv("SAFETYMAP_ROBOTS_DIR"); dir && *dir) return dir;
  return SAFETYMAP_DEFAULT_ROBOTS_DIR;
}

std::string shipped_robot_path(const std::string& name) {
  const std::filesystem::path path = std::filesystem::path(shipped_robots_dir()) / (name + ".urdf");
  if (!std::filesystem::exists(path)) {
    std::vector<std::string> stems;
    for (const auto& entry : std::filesystem::directory_iterator(shipped_robots_dir())) {
      if (entry.path().extension() == ".urdf") stems.push_back(entry.path().stem().string());
    }
    std::sort(stems.begin(), stems.end());
    std::string names;
    for (const std::string& stem : stems) names += (names.empty() ? "" : ", ") + stem;
    throw InvalidInput("robot '" + name + "' is not shipped; shipped robots: " + names);
  }
  return path.string();
}

}  // namespace safetymap::engine
