#include "core/model/link_shapes.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace safetymap {

std::string_view to_string(LinkShapeKind kind) {
  switch (kind) {
    case LinkShapeKind::kBox:
      return "box";
    case LinkShapeKind::kCylinder:
      return "cylinder";
    case LinkShapeKind::kSphere:
      return "sphere";
    case LinkShapeKind::kCapsule:
      return "capsule";
    case LinkShapeKind::kHull:
      return "hull";
  }
  return "box";
}

std::string_view to_string(LinkShapeSource source) {
  switch (source) {
    case LinkShapeSource::kUrdfCollision:
      return "urdf_collision";
    case LinkShapeSource::kLinkCapsule:
      return "link_capsule";
    case LinkShapeSource::kUrdfCollisionMesh:
      return "urdf_collision_mesh";
  }
  return "urdf_collision";
}

std::string unread_mesh_message(const UnreadMesh& mesh) {
  return "link '" + mesh.link + "': collision " + std::to_string(mesh.collision) + " mesh '" +
         mesh.path + "' is not read: " + mesh.reason +
         "; the link has no shape from it, so whole-arm requests (QueryPoint with joint "
         "velocities, CheckTrajectory, StreamSpeedLimit) are refused until the mesh is read or "
         "the link has a capsule (--link-capsule " +
         mesh.link + "=RADIUS); --require-shapes makes an unread mesh an error at registration";
}

std::string hull_points_problem(const std::vector<Vec3>& points) {
  if (points.size() < 4) {
    return std::to_string(points.size()) + (points.size() == 1 ? " point" : " points") +
           ", fewer than the 4 a hull needs";
  }
  // The farthest pair, then the point farthest from their line, then from their plane.
  const Vec3& a = points[0];
  std::size_t far = 0;
  for (std::size_t i = 1; i < points.size(); ++i) {
    if ((points[i] - a).squaredNorm() > (points[far] - a).squaredNorm()) far = i;
  }
  const Vec3 ab = points[far] - a;
  const double extent = ab.norm();
  const std::string flat = "all " + std::to_string(points.size()) + " points lie ";
  if (!(extent > 0.0)) return flat + "at one place";
  std::size_t off_line = 0;
  double line_distance = 0.0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const double d = ab.cross(points[i] - a).norm() / extent;
    if (d > line_distance) line_distance = d, off_line = i;
  }
  if (!(line_distance > 1e-9 * extent)) return flat + "on one line";
  const Vec3 normal = ab.cross(points[off_line] - a).normalized();
  double plane_distance = 0.0;
  for (const Vec3& p : points)
    plane_distance = std::max(plane_distance, std::abs(normal.dot(p - a)));
  if (!(plane_distance > 1e-9 * extent)) return flat + "in one plane";
  return "";
}

std::vector<LinkCheckedPoint> link_checked_points(const std::vector<LinkShape>& shapes) {
  std::vector<LinkCheckedPoint> out;
  for (std::size_t s = 0; s < shapes.size(); ++s) {
    const LinkShape& shape = shapes[s];
    const auto add = [&](const std::string& suffix, const Vec3& p_B, double offset) {
      out.push_back({static_cast<int>(s), shape.name + "." + suffix, shape.body, p_B, offset});
    };
    switch (shape.kind) {
      case LinkShapeKind::kBox:
        for (int v = 0; v < 8; ++v) {
          const Vec3 corner(v & 1 ? 0.5 : -0.5, v & 2 ? 0.5 : -0.5, v & 4 ? 0.5 : -0.5);
          add("v" + std::to_string(v),
              shape.X_body_shape.apply(corner.cwiseProduct(shape.box_size)), 0.0);
        }
        break;
      case LinkShapeKind::kCylinder:
        for (int rim = 0; rim < 2; ++rim) {
          const double z = (rim == 0 ? -0.5 : 0.5) * shape.length_m;
          for (int k = 0; k < kCylinderRimPoints; ++k) {
            const double angle = 2.0 * std::numbers::pi * k / kCylinderRimPoints;
            const Vec3 p(shape.radius_m * std::cos(angle), shape.radius_m * std::sin(angle), z);
            add("rim" + std::to_string(rim) + "_p" + std::to_string(k), shape.X_body_shape.apply(p),
                0.0);
          }
        }
        break;
      case LinkShapeKind::kSphere:
        add("centre", shape.X_body_shape.p, shape.radius_m);
        break;
      case LinkShapeKind::kCapsule:
        add("end0", shape.segment_body[0], shape.radius_m);
        add("end1", shape.segment_body[1], shape.radius_m);
        break;
      case LinkShapeKind::kHull:
        for (std::size_t v = 0; v < shape.hull_vertices.size(); ++v) {
          add("v" + std::to_string(v), shape.X_body_shape.apply(shape.hull_vertices[v]), 0.0);
        }
        break;
    }
  }
  return out;
}

}  // namespace safetymap
