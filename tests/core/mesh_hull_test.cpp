// URDF collision meshes (issue #26): STL, COLLADA and OBJ files made here, read with assimp,
// reduced to a convex hull that contains them, and every unread mesh named with its fix.
#include "core/model/mesh_hull.hpp"

#include <gmock/gmock.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <set>

#include "core/common/error.hpp"
#include "core/model/urdf_loader.hpp"
#include "tests/support/error_of.hpp"
#include "tests/support/mesh_files.hpp"

namespace safetymap {
namespace {

using testing::ascii_stl;
using testing::box_triangles;
using testing::collada_cube;
using testing::error_of;
using ::testing::HasSubstr;

// Containment is checked to this tolerance (m): qhull's planes are exact to rounding.
constexpr double kInsideTolerance = 1e-9;
// assimp reads coordinates in single precision: a file's 0.3 is read as 0.30000001192...
constexpr double kFloatTolerance = 1e-7;

class MeshFiles : public ::testing::Test {
 protected:
  MeshFiles() {
    dir_ = std::filesystem::path(::testing::TempDir()) /
           ("safetymap_mesh_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir_);
  }
  ~MeshFiles() override { std::filesystem::remove_all(dir_); }
  std::string write(const std::string& name, const std::string& text) const {
    const std::filesystem::path path = dir_ / name;
    std::filesystem::create_directories(path.parent_path());
    std::ofstream(path, std::ios::binary) << text;
    return path.string();
  }
  std::filesystem::path dir_;
};

std::string binary_stl(const std::vector<std::array<Vec3, 3>>& triangles) {
  std::string out(80, ' ');
  const auto put = [&](const void* data, std::size_t size) {
    out.append(static_cast<const char*>(data), size);
  };
  const auto count = static_cast<std::uint32_t>(triangles.size());
  put(&count, 4);
  for (const auto& t : triangles) {
    const float normal[3] = {0, 0, 0};
    put(normal, sizeof normal);
    for (const Vec3& v : t) {
      const float p[3] = {static_cast<float>(v.x()), static_cast<float>(v.y()),
                          static_cast<float>(v.z())};
      put(p, sizeof p);
    }
    const std::uint16_t attributes = 0;
    put(&attributes, 2);
  }
  return out;
}

// A UV sphere of radius r: every vertex is on the sphere, so every one is a hull vertex.
std::vector<std::array<Vec3, 3>> sphere_triangles(double r, int rings, int sectors) {
  const auto at = [&](int i, int j) {
    if (i == 0 || i == rings) return Vec3(0, 0, i == 0 ? r : -r);  // one point at each pole
    const double theta = std::numbers::pi * i / rings;
    const double phi = 2 * std::numbers::pi * (j % sectors) / sectors;
    return Vec3(r * std::sin(theta) * std::cos(phi), r * std::sin(theta) * std::sin(phi),
                r * std::cos(theta));
  };
  std::vector<std::array<Vec3, 3>> out;
  for (int i = 0; i < rings; ++i) {
    for (int j = 0; j < sectors; ++j) {
      if (i > 0) out.push_back({at(i, j), at(i + 1, j), at(i, j + 1)});
      if (i + 1 < rings) out.push_back({at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)});
    }
  }
  return out;
}

// How far p lies outside the hull's facet planes (<= 0 inside).
double outside(const ConvexHull& hull, const Vec3& p) {
  double d = -std::numeric_limits<double>::infinity();
  for (const HullFacet& f : hull.facets) d = std::max(d, f.normal.dot(p) - f.offset);
  return d;
}

std::set<std::array<double, 3>> point_set(const std::vector<Vec3>& points) {
  std::set<std::array<double, 3>> out;
  for (const Vec3& p : points) out.insert({p.x(), p.y(), p.z()});
  return out;
}

// Each of `expected` matched by one of `actual` within `tolerance`, and as many of each.
void expect_same_points(const std::vector<Vec3>& actual, const std::vector<Vec3>& expected,
                        double tolerance) {
  ASSERT_EQ(actual.size(), expected.size());
  for (const Vec3& e : expected) {
    int matches = 0;
    for (const Vec3& a : actual) matches += (a - e).cwiseAbs().maxCoeff() <= tolerance ? 1 : 0;
    EXPECT_EQ(matches, 1) << e.transpose();
  }
}

TEST_F(MeshFiles, AsciiStlCubeKeepsItsEightCorners) {
  const std::string file =
      write("cube.stl", ascii_stl(box_triangles(Vec3(-0.1, -0.05, 0.0), Vec3(0.1, 0.05, 0.3))));
  const std::vector<Vec3> vertices = read_mesh_vertices(file);
  EXPECT_EQ(vertices.size(), 36u);  // three per triangle, as the file lists them
  const ReducedHull hull = reduced_hull(vertices, kDefaultMaxHullVertices);
  std::vector<Vec3> corners;
  for (int v = 0; v < 8; ++v) {
    corners.emplace_back(v & 1 ? 0.1 : -0.1, v & 2 ? 0.05 : -0.05, v & 4 ? 0.3 : 0.0);
  }
  expect_same_points(hull.vertices, corners, kFloatTolerance);
  EXPECT_EQ(hull.hull_vertices, 8);
  EXPECT_EQ(hull.growth_m, 0.0);
  EXPECT_EQ(hull.volume_ratio, 1.0);
  EXPECT_NEAR(convex_hull(hull.vertices).volume_m3, 0.2 * 0.1 * 0.3, 1e-9);
}

TEST(ConvexHullOf, RandomPointsMatchABruteForceHull) {
  std::mt19937 random(7);
  std::uniform_real_distribution<double> coordinate(-1.0, 1.0);
  std::vector<Vec3> points;
  for (int i = 0; i < 40; ++i) {
    points.emplace_back(coordinate(random), coordinate(random), coordinate(random));
  }
  // Brute force: a triangle is a facet when every point is on one side of its plane; the hull's
  // vertices are the corners of the facets.
  std::set<std::size_t> brute;
  for (std::size_t i = 0; i < points.size(); ++i) {
    for (std::size_t j = i + 1; j < points.size(); ++j) {
      for (std::size_t k = j + 1; k < points.size(); ++k) {
        const Vec3 n = (points[j] - points[i]).cross(points[k] - points[i]);
        int above = 0, below = 0;
        for (const Vec3& p : points) {
          const double side = n.dot(p - points[i]);
          above += side > 1e-12 ? 1 : 0;
          below += side < -1e-12 ? 1 : 0;
        }
        if (above == 0 || below == 0) brute.insert({i, j, k});
      }
    }
  }
  std::vector<Vec3> expected;
  for (const std::size_t i : brute) expected.push_back(points[i]);
  const ConvexHull hull = convex_hull(points);
  EXPECT_EQ(point_set(hull.vertices), point_set(expected));
  for (const Vec3& p : points) EXPECT_LE(outside(hull, p), kInsideTolerance);
}

TEST_F(MeshFiles, BinaryStlSphereReducedHullContainsEveryVertexAndSaysHowMuchItGrows) {
  const double r = 0.05;
  const std::string file = write("sphere.stl", binary_stl(sphere_triangles(r, 10, 20)));
  const std::vector<Vec3> vertices = read_mesh_vertices(file);
  // 9 rings of 20 and both poles, each a hull vertex (float coordinates, as the file has them).
  const ReducedHull all = reduced_hull(vertices, kMaxHullVertices);
  EXPECT_EQ(all.hull_vertices, 9 * 20 + 2);
  EXPECT_EQ(point_set(all.vertices), point_set(vertices));
  EXPECT_EQ(all.growth_m, 0.0);

  const ReducedHull kept = reduced_hull(vertices, 16);
  EXPECT_EQ(kept.hull_vertices, 9 * 20 + 2);
  ASSERT_LE(kept.vertices.size(), 16u);
  ASSERT_GE(kept.vertices.size(), 4u);
  const ConvexHull reduced = convex_hull(kept.vertices);
  double worst = -1.0;
  for (const Vec3& v : vertices) worst = std::max(worst, outside(reduced, v));
  EXPECT_LE(worst, kInsideTolerance);  // every original vertex inside the kept hull
  // The growth bounds how far the kept hull reaches beyond the original (inside the sphere).
  double beyond_sphere = 0.0;
  for (const Vec3& v : kept.vertices) beyond_sphere = std::max(beyond_sphere, v.norm() - r);
  EXPECT_GT(kept.growth_m, 0.0);
  EXPECT_LE(beyond_sphere, kept.growth_m + 1e-12);
  EXPECT_LT(kept.growth_m, 0.5 * r);
  const double full_volume = convex_hull(vertices).volume_m3;
  EXPECT_NEAR(kept.volume_ratio, reduced.volume_m3 / full_volume, 1e-9);
  EXPECT_GT(kept.volume_ratio, 1.0);
  std::printf(
      "sphere of 182 hull vertices kept as %zu: growth %.6g m (r = %g m), volume ratio "
      "%.6g\n",
      kept.vertices.size(), kept.growth_m, r, kept.volume_ratio);
}

TEST_F(MeshFiles, ColladaUnitAndNodeTransformAppliedUpAxisKept) {
  const std::string file = write("cube.dae", collada_cube());
  const ReducedHull hull = reduced_hull(read_mesh_vertices(file), kDefaultMaxHullVertices);
  std::vector<Vec3> corners;  // z up, as written
  for (int v = 0; v < 8; ++v) {
    corners.emplace_back(v & 1 ? 0.05 : -0.05, v & 2 ? 0.05 : -0.05, v & 4 ? 0.25 : 0.15);
  }
  expect_same_points(hull.vertices, corners, kFloatTolerance);
}

TEST_F(MeshFiles, ObjTetrahedron) {
  const std::string file = write("tetra.obj",
                                 "v 0 0 0\nv 0.1 0 0\nv 0 0.2 0\nv 0 0 0.3\nv 0.01 0.01 0.01\n"
                                 "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\nf 1 2 5\n");
  const ReducedHull hull = reduced_hull(read_mesh_vertices(file), kDefaultMaxHullVertices);
  expect_same_points(hull.vertices,
                     {Vec3(0, 0, 0), Vec3(0.1, 0, 0), Vec3(0, 0.2, 0), Vec3(0, 0, 0.3)},
                     kFloatTolerance);
}

TEST(ReducedHullOf, BoundsTheVertexCount) {
  const std::vector<Vec3> cube = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, 0, 1),
                                  Vec3(1, 1, 1)};
  EXPECT_EQ(error_of([&] { reduced_hull(cube, 3); }),
            "max_hull_vertices = 3 must be from 4 to 256");
  EXPECT_EQ(error_of([&] { reduced_hull(cube, 257); }),
            "max_hull_vertices = 257 must be from 4 to 256");
}

TEST_F(MeshFiles, UnreadMeshesSayWhyAndNameTheFix) {
  write("pkg/meshes/good.stl", ascii_stl(box_triangles(Vec3(0, 0, 0), Vec3(0.1, 0.1, 0.1))));
  write("broken.stl", std::string("\x01\x02not a mesh at all", 19));
  write("flat.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n");
  const MeshPaths paths{dir_.string(), {{"demo", (dir_ / "pkg").string()}}};
  const MeshReading reading =
      read_collision_meshes({{"l1", 0, "package://demo/meshes/good.stl", Vec3(2, 1, 1)},
                             {"l1", 1, "missing.stl", Vec3::Ones()},
                             {"l2", 0, "package://other/meshes/part.stl", Vec3::Ones()},
                             {"l2", 1, "broken.stl", Vec3::Ones()},
                             {"l2", 2, "flat.obj", Vec3::Ones()},
                             {"l2", 3, "http://example.com/part.stl", Vec3::Ones()},
                             {"l2", 4, "package://demo/meshes/none.stl", Vec3::Ones()}},
                            paths, kDefaultMaxHullVertices);
  ASSERT_EQ(reading.hulls.size(), 1u);
  const LinkHullSpec& hull = reading.hulls[0];
  EXPECT_EQ(hull.link, "l1");
  EXPECT_EQ(hull.path, "package://demo/meshes/good.stl");
  EXPECT_EQ(hull.vertices.size(), 8u);
  double x_max = 0.0;
  for (const Vec3& v : hull.vertices) x_max = std::max(x_max, v.x());
  EXPECT_NEAR(x_max, 0.2, kFloatTolerance);  // the mesh scale 2 along x
  ASSERT_EQ(reading.unread.size(), 6u);
  const std::string dir = dir_.string();
  EXPECT_EQ(reading.unread[0].reason, "no such file '" + dir +
                                          "/missing.stl' (a relative path is from the URDF's "
                                          "directory)");
  EXPECT_EQ(reading.unread[1].reason,
            "package 'other' is not known: give --package-path other=DIR, DIR the package's "
            "directory");
  EXPECT_THAT(reading.unread[2].reason, HasSubstr("assimp cannot read '" + dir + "/broken.stl': "));
  EXPECT_EQ(reading.unread[3].reason,
            "its vertices have no convex hull: all 6 points lie in one plane");
  EXPECT_EQ(reading.unread[4].reason,
            "its scheme is not read: give a path relative to the URDF, package://NAME/PATH with "
            "--package-path NAME=DIR, or file:///ABSOLUTE");
  EXPECT_EQ(reading.unread[5].reason, "no such file '" + dir +
                                          "/pkg/meshes/none.stl' (package://NAME/PATH is "
                                          "DIR/PATH by --package-path NAME=DIR)");
  EXPECT_EQ(unread_mesh_message(reading.unread[1]),
            "link 'l2': collision 0 mesh 'package://other/meshes/part.stl' is not read: package "
            "'other' is not known: give --package-path other=DIR, DIR the package's directory; "
            "the link has no shape from it, so whole-arm requests (QueryPoint with joint "
            "velocities, CheckTrajectory, StreamSpeedLimit) are refused until the mesh is read "
            "or the link has a capsule (--link-capsule l2=RADIUS); --require-shapes makes an "
            "unread mesh an error at registration");
  EXPECT_EQ(resolve_mesh_path("file:///abs/part.stl", paths), "/abs/part.stl");
  EXPECT_EQ(error_of([&] { resolve_mesh_path("file://rel/part.stl", paths); }),
            "a file:// path must be absolute (file:///DIR/FILE)");
}

// Two links, each with a mesh collision at an origin; link a also has a box.
std::string mesh_urdf() {
  const std::string inertial =
      "<inertial><mass value='1'/><inertia ixx='0.01' ixy='0' ixz='0' iyy='0.01' iyz='0' "
      "izz='0.01'/></inertial>";
  return "<robot name='meshy'><link name='base'/>"
         "<link name='a'>" +
         inertial +
         "<collision><geometry><box size='0.1 0.1 0.1'/></geometry></collision>"
         "<collision><origin xyz='0 0 0.5'/><geometry><mesh filename='a.stl' scale='1 1 "
         "2'/></geometry></collision></link>"
         "<link name='b'>" +
         inertial +
         "<collision><geometry><mesh filename='package://demo/b.dae'/></geometry></collision>"
         "</link>"
         "<joint name='j1' type='revolute'><parent link='base'/><child link='a'/><axis xyz='0 0 "
         "1'/><limit lower='-3' upper='3' effort='1' velocity='1'/></joint>"
         "<joint name='j2' type='revolute'><parent link='a'/><child link='b'/><origin xyz='0 0 "
         "1'/><axis xyz='0 1 0'/><limit lower='-3' upper='3' effort='1' velocity='1'/></joint>"
         "</robot>";
}

TEST(MeshShapes, HullsBecomeShapesWithEveryVertexChecked) {
  UrdfOptions options;
  const Model first = load_urdf_string(mesh_urdf(), options);
  ASSERT_EQ(first.links().meshes.size(), 2u);
  EXPECT_EQ(first.links().meshes[0].filename, "a.stl");
  EXPECT_EQ(first.links().meshes[0].collision, 1);
  EXPECT_EQ(first.links().meshes[0].scale, Vec3(1, 1, 2));
  ASSERT_EQ(first.links().unread_meshes.size(), 2u);  // nothing sent: both named
  EXPECT_THAT(first.warnings(), ::testing::Contains(HasSubstr(
                                    "link 'b': collision 0 mesh 'package://demo/b.dae' is not "
                                    "read: no hull of it was sent with the robot")));
  std::vector<Vec3> cube;
  for (int v = 0; v < 8; ++v) cube.emplace_back(v & 1 ? 0.1 : -0.1, v & 2 ? 0.1 : -0.1, v & 4);
  options.links.hulls.push_back({"a", 1, "a.stl", cube, 8, 0.0, 1.0});
  options.links.unread_meshes.push_back(
      {"b", 0, "package://demo/b.dae", "package 'demo' is not known"});
  const Model model = load_urdf_string(mesh_urdf(), options);
  ASSERT_EQ(model.links().shapes.size(), 2u);
  const LinkShape& hull = model.links().shapes[1];
  EXPECT_EQ(hull.name, "hull0");
  EXPECT_EQ(hull.kind, LinkShapeKind::kHull);
  EXPECT_EQ(to_string(hull.source), "urdf_collision_mesh");
  EXPECT_EQ(hull.mesh_path, "a.stl");
  const std::vector<LinkCheckedPoint> points = link_checked_points(model.links().shapes);
  ASSERT_EQ(points.size(), 8u + 8u);
  EXPECT_EQ(points[13].name, "hull0.v5");
  EXPECT_EQ(points[13].p_B, cube[5] + Vec3(0, 0, 0.5));  // the collision origin applied
  ASSERT_EQ(model.links().unread_meshes.size(), 1u);
  EXPECT_THAT(model.warnings(),
              ::testing::Contains("link 'b': collision 0 mesh 'package://demo/b.dae' is not read: "
                                  "package 'demo' is not known; the link has no shape from it, "
                                  "so whole-arm requests (QueryPoint with joint velocities, "
                                  "CheckTrajectory, StreamSpeedLimit) are refused until the mesh "
                                  "is read or the link has a capsule (--link-capsule b=RADIUS); "
                                  "--require-shapes makes an unread mesh an error at "
                                  "registration"));
}

TEST(MeshShapes, BadHullsNameTheLinkAndTheField) {
  const auto error = [](LinkHullSpec hull) {
    UrdfOptions options;
    options.links.hulls.push_back(std::move(hull));
    return error_of([&] { load_urdf_string(mesh_urdf(), options); });
  };
  EXPECT_EQ(error({"a", 1, "a.stl", {Vec3(0, 0, 0)}, 1, 0.0, 1.0}),
            "link_hulls: link 'a': collision 1: the hull of mesh 'a.stl' has 1 point, fewer than "
            "the 4 a hull needs; a hull needs 4 points not in one plane");
  EXPECT_EQ(error({"a",
                   1,
                   "a.stl",
                   {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(1, 1, 0)},
                   4,
                   0.0,
                   1.0}),
            "link_hulls: link 'a': collision 1: the hull of mesh 'a.stl' has all 4 points lie in "
            "one plane; a hull needs 4 points not in one plane");
  EXPECT_EQ(error({"a",
                   1,
                   "a.stl",
                   {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, 0, NAN)},
                   4,
                   0.0,
                   1.0}),
            "link_hulls: link 'a': collision 1: vertex 3 (0, 0, nan) must be finite and within "
            "1e+03 m");
  EXPECT_EQ(error({"a", 0, "a.stl", {}, 0, 0.0, 1.0}),
            "link_hulls[0]: link 'a' collision 0 is not a <collision> mesh of a link that moves");
  EXPECT_EQ(error({"a", 1, "other.stl", {}, 0, 0.0, 1.0}),
            "link_hulls: link 'a': collision 1: path 'other.stl' is not the URDF's mesh 'a.stl'");
  EXPECT_EQ(error({"a", 1, "a.stl", std::vector<Vec3>(257, Vec3::Zero()), 257, 0.0, 1.0}),
            "link_hulls: link 'a': collision 1: 257 vertices, more than the limit 256 "
            "(--max-hull-vertices at most)");
}

}  // namespace
}  // namespace safetymap
