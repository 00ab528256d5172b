#pragma once
// Where robots come from: the shipped robots/ folder, URDF files and per-joint overrides.
#include <map>
#include <string>

#include "core/model/urdf_loader.hpp"

namespace safetymap::engine {

/// Reads a flat JSON object {"joint": number, ...} (as in robots/puma560.armature.json).
/// Throws InvalidInput naming the file and the offending text.
std::map<std::string, double> read_joint_values_json(const std::string& path);
/// The same for JSON text already read; errors name `where` (e.g. "'robot.json'").
std::map<std::string, double> parse_joint_values_json(const std::string& text,
                                                      const std::string& where);

/// The directory holding the shipped robots: $SAFETYMAP_ROBOTS_DIR, else the build-time path.
std::string shipped_robots_dir();

/// Resolves a shipped robot name (file stem such as "puma560") to its URDF path.
std::string shipped_robot_path(const std::string& name);

}  // namespace safetymap::engine
