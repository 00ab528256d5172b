#pragma once
// Shapes on the links of the chain (issue #26): URDF <collision> primitives and capsules given
// with the robot, and the points of each that the whole-arm check compares (docs/physics.md,
// section 11).
#include <array>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/common/types.hpp"

namespace safetymap {

enum class LinkShapeKind { kBox, kCylinder, kSphere, kCapsule, kHull };
enum class LinkShapeSource { kUrdfCollision, kLinkCapsule, kUrdfCollisionMesh };

/// "box", "cylinder", "sphere", "capsule", "hull".
std::string_view to_string(LinkShapeKind kind);
/// "urdf_collision", "link_capsule", "urdf_collision_mesh".
std::string_view to_string(LinkShapeSource source);

/// Bounds on a robot's shapes (each refused beyond, naming the limit).
inline constexpr int kMaxLinkShapes = 256;          // shapes on the links of one robot
inline constexpr int kCylinderRimPoints = 16;       // checked points on each rim circle
inline constexpr int kMaxLinkRegionsPerLink = 12;   // every ISO/TS 15066 body region once
inline constexpr int kMaxHullVertices = 256;        // vertices of one mesh's hull
inline constexpr int kMaxRobotHullVertices = 4096;  // hull vertices of one robot, all meshes

/// A capsule as `--link-capsule LINK=RADIUS[,x1,y1,z1,x2,y2,z2]` gives it: the segment in the
/// link's frame; without it, from the link frame's origin to its one child joint's origin.
struct LinkCapsuleSpec {
  std::string link;
  double radius_m = 0.0;
  std::optional<std::array<Vec3, 2>> segment;
};

/// The convex hull of a URDF <collision> mesh, read where the files are (the CLI): the mesh
/// `collision` (index among the link's <collision> elements) whose filename is `path`.
struct LinkHullSpec {
  std::string link;
  int collision = 0;
  std::string path;            // the URDF's mesh filename, as written
  std::vector<Vec3> vertices;  // collision frame, the mesh scale applied (m)
  int mesh_hull_vertices = 0;  // vertices of the mesh's full convex hull
  double growth_m = 0.0;       // no point of the kept hull lies farther outside the full one
  double volume_ratio = 1.0;   // kept hull / full hull
};

/// A URDF <collision> mesh that could not be read, and why (the reason names the fix).
struct UnreadMesh {
  std::string link;
  int collision = 0;
  std::string path;
  std::string reason;
};

/// The per-robot link options stored with the robot: capsules, each link's body regions, and
/// the collision meshes as read (or not) where the files are.
struct LinkOptions {
  std::vector<LinkCapsuleSpec> capsules;
  std::map<std::string, std::vector<std::string>> regions;  // link -> ISO/TS 15066 regions
  std::vector<LinkHullSpec> hulls;
  std::vector<UnreadMesh> unread_meshes;
  bool empty() const {
    return capsules.empty() && regions.empty() && hulls.empty() && unread_meshes.empty();
  }
};

/// The words of an unread mesh, the same in the registration's warning, in the refusal of a
/// whole-arm request and in the error of --require-shapes.
std::string unread_mesh_message(const UnreadMesh& mesh);

/// Empty when `points` hold 4 points not in one plane (relative tolerance 1e-9 of their
/// extent), else what is wrong ("2 points", "all 5 points lie in one plane").
std::string hull_points_problem(const std::vector<Vec3>& points);

/// One shape on one link of the chain, resolved to the body (dof) that moves it.
struct LinkShape {
  std::string link;
  std::string name;  // kind and index among the link's shapes: "box0", "capsule1"
  LinkShapeKind kind = LinkShapeKind::kBox;
  LinkShapeSource source = LinkShapeSource::kUrdfCollision;
  int body = 0;                  // the dof whose body carries the link
  Pose X_link_shape;             // box, cylinder, sphere: the <collision> origin in the link frame
  Pose X_body_shape;             // the same in the body frame
  Vec3 box_size = Vec3::Zero();  // box: edge lengths along the shape's axes
  double radius_m = 0.0;         // cylinder, sphere, capsule
  double length_m = 0.0;         // cylinder (along the shape's z axis)
  std::array<Vec3, 2> segment_link{Vec3::Zero(), Vec3::Zero()};  // capsule ends, link frame
  std::array<Vec3, 2> segment_body{Vec3::Zero(), Vec3::Zero()};  // capsule ends, body frame
  std::vector<Vec3> hull_vertices;  // hull: collision frame (X_link_shape places them)
  std::string mesh_path;            // hull: the URDF's mesh filename
  int mesh_hull_vertices = 0;       // hull: vertices of the mesh's full convex hull
  double growth_m = 0.0;            // hull: how far the kept hull reaches beyond the full one
  double volume_ratio = 1.0;        // hull: kept / full volume
};

/// A point compared by the whole-arm check, fixed in its body's frame. With offset_m > 0 (a
/// sphere's centre, a capsule's end) the point compared is p + offset_m v / |v|, v the velocity
/// of p: the surface point leading along p's own motion.
struct LinkCheckedPoint {
  int shape = 0;     // index into the model's link shapes
  std::string name;  // "box0.v5", "cylinder0.rim1_p3", "sphere0.centre", "capsule0.end1"
  int body = 0;
  Vec3 p_B = Vec3::Zero();
  double offset_m = 0.0;
};

/// The checked points of the shapes, in shape order: a box's 8 vertices (v0..v7, bit k of the
/// index the sign along axis k), a cylinder's two rims of kCylinderRimPoints each (rim0 at -z),
/// a sphere's centre, a capsule's two ends, every vertex of a hull (v0.. in the hull's order).
std::vector<LinkCheckedPoint> link_checked_points(const std::vector<LinkShape>& shapes);

}  // namespace safetymap
