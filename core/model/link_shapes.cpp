#include "core/model/link_shapes.hpp"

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
  }
  return "box";
}

std::string_view to_string(LinkShapeSource source) {
  return source == LinkShapeSource::kUrdfCollision ? "urdf_collision" : "link_capsule";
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
    }
  }
  return out;
}

}  // namespace safetymap
