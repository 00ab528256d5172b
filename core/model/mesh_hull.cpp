#include "core/model/mesh_hull.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <limits>

#include <assimp/config.h>
#include <assimp/scene.h>
#include <assimp/Importer.hpp>

extern "C" {
#include <libqhull_r/qhull_ra.h>
}

#include "core/common/error.hpp"

namespace safetymap {
namespace {

// qhull's messages go to a memory stream; the first line is kept.
class QhullRun {
 public:
  explicit QhullRun(std::vector<coordT>& coordinates) {
    errors_ = open_memstream(&error_text_, &error_size_);
    qh_zero(&qh_, errors_);
    char flags[] = "qhull Qt";  // Qt: triangulated facets
    exit_code_ = qh_new_qhull(&qh_, 3, static_cast<int>(coordinates.size() / 3), coordinates.data(),
                              False, flags, nullptr, errors_);
  }
  ~QhullRun() {
    qh_freeqhull(&qh_, !qh_ALL);
    int still_long = 0, total_long = 0;
    qh_memfreeshort(&qh_, &still_long, &total_long);
    if (errors_) std::fclose(errors_);
    std::free(error_text_);
  }
  QhullRun(const QhullRun&) = delete;
  QhullRun& operator=(const QhullRun&) = delete;

  bool ok() const { return exit_code_ == 0; }
  std::string error() {
    if (errors_) std::fflush(errors_);
    std::string text = error_text_ ? std::string(error_text_, error_size_) : std::string();
    const auto start = text.find_first_not_of(" \n");
    text = start == std::string::npos ? "" : text.substr(start);
    return text.substr(0, text.find('\n'));
  }
  qhT* qh() { return &qh_; }

 private:
  qhT qh_;
  FILE* errors_ = nullptr;
  char* error_text_ = nullptr;
  std::size_t error_size_ = 0;
  int exit_code_ = 0;
};

Vec3 centroid(const std::vector<Vec3>& points) {
  Vec3 sum = Vec3::Zero();
  for (const Vec3& p : points) sum += p;
  return sum / static_cast<double>(points.size());
}

// The least s with every point inside the hull scaled by s about c (c inside the hull).
double scale_needed(const ConvexHull& hull, const Vec3& c, const Vec3& p) {
  double s = 0.0;
  for (const HullFacet& f : hull.facets) {
    s = std::max(s, f.normal.dot(p - c) / (f.offset - f.normal.dot(c)));
  }
  return s;
}

// Four vertices spanning a tetrahedron: the farthest pair, the farthest from their line and
// from their plane.
std::vector<std::size_t> initial_simplex(const std::vector<Vec3>& v) {
  std::size_t a = 0, b = 0;
  for (std::size_t i = 1; i < v.size(); ++i) {
    if ((v[i] - v[0]).squaredNorm() > (v[a] - v[0]).squaredNorm()) a = i;
  }
  for (std::size_t i = 0; i < v.size(); ++i) {
    if ((v[i] - v[a]).squaredNorm() > (v[b] - v[a]).squaredNorm()) b = i;
  }
  const Vec3 ab = v[b] - v[a];
  std::size_t c = a;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (ab.cross(v[i] - v[a]).squaredNorm() > ab.cross(v[c] - v[a]).squaredNorm()) c = i;
  }
  const Vec3 normal = ab.cross(v[c] - v[a]);
  std::size_t d = a;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (std::abs(normal.dot(v[i] - v[a])) > std::abs(normal.dot(v[d] - v[a]))) d = i;
  }
  return {a, b, c, d};
}

void collect_vertices(const aiScene& scene, const aiNode& node, const aiMatrix4x4& parent,
                      int depth, std::vector<Vec3>& out) {
  if (depth > kMaxMeshNodeDepth) {
    throw InvalidInput("its node tree is deeper than " + std::to_string(kMaxMeshNodeDepth) +
                       " levels");
  }
  const aiMatrix4x4 transform = parent * node.mTransformation;
  for (unsigned m = 0; m < node.mNumMeshes; ++m) {
    if (node.mMeshes[m] >= scene.mNumMeshes) continue;
    const aiMesh& mesh = *scene.mMeshes[node.mMeshes[m]];
    if (out.size() + mesh.mNumVertices > kMaxMeshVertices) {
      throw InvalidInput("it has more than " + std::to_string(kMaxMeshVertices) +
                         " vertices, the limit kMaxMeshVertices");
    }
    for (unsigned i = 0; i < mesh.mNumVertices; ++i) {
      const aiVector3D p = transform * mesh.mVertices[i];
      out.emplace_back(p.x, p.y, p.z);
    }
  }
  for (unsigned k = 0; k < node.mNumChildren; ++k) {
    collect_vertices(scene, *node.mChildren[k], transform, depth + 1, out);
  }
}

}  // namespace

ConvexHull convex_hull(const std::vector<Vec3>& points) {
  if (const std::string problem = hull_points_problem(points); !problem.empty()) {
    throw InvalidInput("its vertices have no convex hull: " + problem);
  }
  std::vector<coordT> coordinates;
  coordinates.reserve(points.size() * 3);
  for (const Vec3& p : points) coordinates.insert(coordinates.end(), {p.x(), p.y(), p.z()});
  QhullRun run(coordinates);
  if (!run.ok()) throw InvalidInput("qhull found no convex hull: " + run.error());
  qhT* qh = run.qh();
  ConvexHull hull;
  vertexT* vertex = nullptr;
  FORALLvertices {
    const int id = qh_pointid(qh, vertex->point);
    if (id >= 0 && static_cast<std::size_t>(id) < points.size()) {
      hull.vertices.push_back(points[static_cast<std::size_t>(id)]);
    }
  }
  facetT* facet = nullptr;
  FORALLfacets {
    hull.facets.push_back(
        {Vec3(facet->normal[0], facet->normal[1], facet->normal[2]), -facet->offset});
  }
  qh_getarea(qh, qh->facet_list);
  hull.volume_m3 = qh->totvol;
  return hull;
}

ReducedHull reduced_hull(const std::vector<Vec3>& points, int max_vertices) {
  if (max_vertices < kMinHullVertices || max_vertices > kMaxHullVertices) {
    throw InvalidInput("max_hull_vertices = " + std::to_string(max_vertices) + " must be from " +
                       std::to_string(kMinHullVertices) + " to " +
                       std::to_string(kMaxHullVertices));
  }
  const ConvexHull full = convex_hull(points);
  ReducedHull out;
  out.hull_vertices = static_cast<int>(full.vertices.size());
  if (out.hull_vertices <= max_vertices) {
    out.vertices = full.vertices;
    return out;
  }
  std::vector<bool> kept(full.vertices.size(), false);
  std::vector<Vec3> subset;
  for (const std::size_t i : initial_simplex(full.vertices)) {
    if (!kept[i]) subset.push_back(full.vertices[i]);
    kept[i] = true;
  }
  ConvexHull reduced = convex_hull(subset);
  // The candidates: every vertex of the full hull, or an even spread of kMaxHullCandidates of
  // them (the final scale below still covers every vertex, so the kept hull contains the mesh).
  const std::size_t stride = (full.vertices.size() + kMaxHullCandidates - 1) / kMaxHullCandidates;
  while (static_cast<int>(subset.size()) < max_vertices) {
    const Vec3 c = centroid(reduced.vertices);
    double worst = 1.0 + 1e-12;  // a vertex on the kept hull's surface is inside already
    std::size_t worst_at = full.vertices.size();
    for (std::size_t i = 0; i < full.vertices.size(); i += stride) {
      if (kept[i]) continue;
      const double s = scale_needed(reduced, c, full.vertices[i]);
      if (s > worst) worst = s, worst_at = i;
    }
    if (worst_at == full.vertices.size()) break;  // every vertex inside already
    kept[worst_at] = true;
    subset.push_back(full.vertices[worst_at]);
    reduced = convex_hull(subset);
  }
  const Vec3 c = centroid(reduced.vertices);
  double s = 1.0;
  for (const Vec3& p : full.vertices) s = std::max(s, scale_needed(reduced, c, p));
  double reach = 0.0;
  for (const Vec3& p : reduced.vertices) {
    out.vertices.push_back(c + s * (p - c));
    reach = std::max(reach, (p - c).norm());
  }
  out.growth_m = (s - 1.0) * reach;
  out.volume_ratio = std::max(1.0, s * s * s * reduced.volume_m3 / full.volume_m3);
  return out;
}

std::vector<Vec3> read_mesh_vertices(const std::string& file) {
  std::error_code error;
  const auto status = std::filesystem::status(file, error);
  if (error || !std::filesystem::exists(status)) throw InvalidInput("no such file '" + file + "'");
  if (!std::filesystem::is_regular_file(status)) {
    throw InvalidInput("'" + file + "' is not a regular file");
  }
  const std::uintmax_t bytes = std::filesystem::file_size(file, error);
  if (error) throw InvalidInput("cannot read '" + file + "': " + error.message());
  if (bytes > kMaxMeshFileBytes) {
    throw InvalidInput("'" + file + "' has " + std::to_string(bytes) +
                       " bytes, more than the limit " + std::to_string(kMaxMeshFileBytes) +
                       " (kMaxMeshFileBytes)");
  }
  Assimp::Importer importer;
  importer.SetPropertyBool(AI_CONFIG_IMPORT_COLLADA_IGNORE_UP_DIRECTION, true);
  const aiScene* scene = importer.ReadFile(file, 0);
  if (!scene || !scene->mRootNode) {
    throw InvalidInput("assimp cannot read '" + file + "': " + importer.GetErrorString());
  }
  std::vector<Vec3> vertices;
  try {
    collect_vertices(*scene, *scene->mRootNode, aiMatrix4x4(), 0, vertices);
  } catch (const InvalidInput& e) {
    throw InvalidInput("'" + file + "': " + e.what());
  }
  if (vertices.empty()) throw InvalidInput("'" + file + "' holds no mesh vertices");
  for (const Vec3& p : vertices) {
    if (!p.allFinite()) throw InvalidInput("'" + file + "' has a non-finite vertex");
  }
  return vertices;
}

std::string resolve_mesh_path(const std::string& filename, const MeshPaths& paths) {
  constexpr std::string_view kPackage = "package://";
  constexpr std::string_view kFile = "file://";
  if (filename.starts_with(kPackage)) {
    const std::string rest = filename.substr(kPackage.size());
    const std::size_t slash = rest.find('/');
    const std::string name = rest.substr(0, slash);
    if (name.empty() || slash == std::string::npos || slash + 1 == rest.size()) {
      throw InvalidInput("it is not package://NAME/PATH");
    }
    const auto dir = paths.packages.find(name);
    if (dir == paths.packages.end()) {
      throw InvalidInput("package '" + name + "' is not known: give --package-path " + name +
                         "=DIR, DIR the package's directory");
    }
    return (std::filesystem::path(dir->second) / rest.substr(slash + 1)).string();
  }
  if (filename.starts_with(kFile)) {
    const std::string path = filename.substr(kFile.size());
    if (!std::filesystem::path(path).is_absolute()) {
      throw InvalidInput("a file:// path must be absolute (file:///DIR/FILE)");
    }
    return path;
  }
  if (filename.find("://") != std::string::npos) {
    throw InvalidInput(
        "its scheme is not read: give a path relative to the URDF, package://NAME/PATH with "
        "--package-path NAME=DIR, or file:///ABSOLUTE");
  }
  if (filename.empty()) throw InvalidInput("the filename is empty");
  const std::filesystem::path path(filename);
  if (path.is_absolute()) return filename;
  return (std::filesystem::path(paths.urdf_dir.empty() ? "." : paths.urdf_dir) / path).string();
}

MeshReading read_collision_meshes(const std::vector<MeshCollision>& meshes, const MeshPaths& paths,
                                  int max_hull_vertices) {
  MeshReading out;
  for (const MeshCollision& mesh : meshes) {
    try {
      const std::string file = resolve_mesh_path(mesh.filename, paths);
      std::vector<Vec3> vertices;
      try {
        vertices = read_mesh_vertices(file);
      } catch (const InvalidInput& e) {
        std::string hint;
        if (mesh.filename.starts_with("package://")) {
          hint = " (package://NAME/PATH is DIR/PATH by --package-path NAME=DIR)";
        } else if (!mesh.filename.starts_with("file://") &&
                   !std::filesystem::path(mesh.filename).is_absolute()) {
          hint = " (a relative path is from the URDF's directory)";
        }
        throw InvalidInput(e.what() + hint);
      }
      for (Vec3& p : vertices) p = p.cwiseProduct(mesh.scale);
      const ReducedHull hull = reduced_hull(vertices, max_hull_vertices);
      out.hulls.push_back({mesh.link, mesh.collision, mesh.filename, hull.vertices,
                           hull.hull_vertices, hull.growth_m, hull.volume_ratio});
    } catch (const InvalidInput& e) {
      out.unread.push_back({mesh.link, mesh.collision, mesh.filename, e.what()});
    }
  }
  return out;
}

}  // namespace safetymap
