#pragma once
// The shipped robots (robots/*.urdf), loaded once per test binary, and the paper's payload.
#include <map>
#include <string>

#include "core/model/urdf_loader.hpp"
#include "core/payload/payload.hpp"

namespace safetymap::testing {

/// robots/<name>.urdf with default options, cached.
inline const Model& shipped_model(const std::string& name) {
  static std::map<std::string, Model> cache;
  auto it = cache.find(name);
  if (it == cache.end()) {
    it = cache
             .emplace(name, load_urdf_file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/" + name +
                                           ".urdf"))
             .first;
  }
  return it->second;
}

/// The paper's payload (2 kg, com (0.05, 0.01, 0.015) m, inertia diag(0.2, 0.3, 0.4) kg m^2)
/// with one point of interest 0.1 m along the tip's z axis.
inline Payload paper_payload(const std::string& point_name) {
  Payload p;
  p.mass_kg = 2.0;
  p.p_ECm = Vec3(0.05, 0.01, 0.015);
  p.I_Cm_E = Vec3(0.2, 0.3, 0.4).asDiagonal();
  p.points.push_back({point_name, Vec3(0.0, 0.0, 0.1)});
  return p;
}

}  // namespace safetymap::testing
