#pragma once
// Small mesh files made by tests (issue #26): an ASCII STL of a box and a COLLADA cube.
#include <array>
#include <sstream>
#include <string>
#include <vector>

#include "core/common/types.hpp"

namespace safetymap::testing {

// The 12 triangles of the box [lo, hi].
inline std::vector<std::array<Vec3, 3>> box_triangles(const Vec3& lo, const Vec3& hi) {
  const auto corner = [&](int v) {
    return Vec3(v & 1 ? hi.x() : lo.x(), v & 2 ? hi.y() : lo.y(), v & 4 ? hi.z() : lo.z());
  };
  const int faces[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  std::vector<std::array<Vec3, 3>> out;
  for (const auto& f : faces) {
    out.push_back({corner(f[0]), corner(f[1]), corner(f[2])});
    out.push_back({corner(f[0]), corner(f[2]), corner(f[3])});
  }
  return out;
}

inline std::string ascii_stl(const std::vector<std::array<Vec3, 3>>& triangles) {
  std::ostringstream text;
  text.precision(17);
  text << "solid part\n";
  for (const auto& t : triangles) {
    text << " facet normal 0 0 0\n  outer loop\n";
    for (const Vec3& v : t) text << "   vertex " << v.x() << " " << v.y() << " " << v.z() << "\n";
    text << "  endloop\n endfacet\n";
  }
  text << "endsolid part\n";
  return text.str();
}

// A COLLADA cube of edge 100 units in millimetres, translated by a node and declared Z up.
inline std::string collada_cube() {
  std::string positions;
  for (int v = 0; v < 8; ++v) {
    positions +=
        std::string(v & 1 ? "50 " : "-50 ") + (v & 2 ? "50 " : "-50 ") + (v & 4 ? "50 " : "-50 ");
  }
  std::string indices;
  for (const auto& t : box_triangles(Vec3(-50, -50, -50), Vec3(50, 50, 50))) {
    for (const Vec3& p : t) {
      const int v = (p.x() > 0 ? 1 : 0) + (p.y() > 0 ? 2 : 0) + (p.z() > 0 ? 4 : 0);
      indices += std::to_string(v) + " ";
    }
  }
  return R"(<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="millimeter" meter="0.001"/><up_axis>Z_UP</up_axis></asset>
  <library_geometries>
    <geometry id="cube" name="cube"><mesh>
      <source id="cube-positions">
        <float_array id="cube-positions-array" count="24">)" +
         positions + R"(</float_array>
        <technique_common><accessor source="#cube-positions-array" count="8" stride="3">
          <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
        </accessor></technique_common>
      </source>
      <vertices id="cube-vertices"><input semantic="POSITION" source="#cube-positions"/></vertices>
      <triangles count="12"><input semantic="VERTEX" source="#cube-vertices" offset="0"/>
        <p>)" +
         indices + R"(</p></triangles>
    </mesh></geometry>
  </library_geometries>
  <library_visual_scenes>
    <visual_scene id="scene" name="scene">
      <node id="part" name="part"><translate>0 0 200</translate>
        <instance_geometry url="#cube"/></node>
    </visual_scene>
  </library_visual_scenes>
  <scene><instance_visual_scene url="#scene"/></scene>
</COLLADA>
)";
}

}  // namespace safetymap::testing
