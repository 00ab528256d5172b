#pragma once
// URDF <collision> meshes (STL, COLLADA, OBJ through assimp) reduced to the vertices of a convex
// hull that contains them (qhull), read where the files are: the CLI (issue #26;
// docs/physics.md, section 11). The server gets the vertices, never files.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "core/model/model.hpp"

namespace safetymap {

inline constexpr int kDefaultMaxHullVertices = 64;  // --max-hull-vertices
inline constexpr int kMinHullVertices = 4;          // a tetrahedron
inline constexpr std::uintmax_t kMaxMeshFileBytes = std::uintmax_t{64} << 20;
inline constexpr std::size_t kMaxMeshVertices = 4'000'000;  // every mesh of one file
inline constexpr int kMaxMeshNodeDepth = 256;               // a COLLADA node tree
inline constexpr std::size_t kMaxHullCandidates = 4096;     // vertices the reduction picks from

/// One facet plane of a convex hull: normal . x <= offset inside.
struct HullFacet {
  Vec3 normal = Vec3::Zero();
  double offset = 0.0;
};

struct ConvexHull {
  std::vector<Vec3> vertices;
  std::vector<HullFacet> facets;
  double volume_m3 = 0.0;
};

/// The convex hull of `points` (qhull). Throws InvalidInput saying why for fewer than 4 points,
/// points in one plane, or a qhull error.
ConvexHull convex_hull(const std::vector<Vec3>& points);

/// At most `max_vertices` vertices whose hull contains the hull of `points`: the full hull when
/// it has that few, else a subset of its vertices (each added where the hull lacks most, from at
/// most kMaxHullCandidates evenly spread), scaled about their centroid by the least factor
/// s >= 1 that puts every full-hull vertex inside.
struct ReducedHull {
  std::vector<Vec3> vertices;
  int hull_vertices = 0;      // of the full hull
  double growth_m = 0.0;      // (s - 1) max |p - c|: no point of it lies farther outside the full
  double volume_ratio = 1.0;  // its volume / the full hull's
};
ReducedHull reduced_hull(const std::vector<Vec3>& points, int max_vertices);

/// Every vertex of every mesh in the file, node transforms applied (COLLADA's <unit> too; its
/// up axis is ignored: z stays up, as ROS reads meshes). Throws InvalidInput with the reason.
std::vector<Vec3> read_mesh_vertices(const std::string& file);

/// Where mesh filenames point: relative paths from the URDF's directory, package://NAME/REST
/// at DIR/REST by --package-path NAME=DIR, file:///ABSOLUTE.
struct MeshPaths {
  std::string urdf_dir;
  std::map<std::string, std::string> packages;
};

/// The file of a URDF mesh filename. Throws InvalidInput naming the fix (an unknown package,
/// an unsupported scheme).
std::string resolve_mesh_path(const std::string& filename, const MeshPaths& paths);

/// Reads each mesh of `meshes`, its scale applied, and reduces it: a hull for each one read,
/// an unread mesh with the reason (naming the flag that fixes it) for each other.
struct MeshReading {
  std::vector<LinkHullSpec> hulls;
  std::vector<UnreadMesh> unread;
};
MeshReading read_collision_meshes(const std::vector<MeshCollision>& meshes, const MeshPaths& paths,
                                  int max_hull_vertices);

}  // namespace safetymap
