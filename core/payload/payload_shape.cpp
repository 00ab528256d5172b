#include "core/payload/payload_shape.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "core/common/error.hpp"
#include "core/model/model.hpp"

namespace safetymap {
namespace {

constexpr double kRotationTolerance = 1e-9;

std::string vector_text(const Vec3& v) {
  return "(" + format_number(v.x()) + ", " + format_number(v.y()) + ", " + format_number(v.z()) +
         ")";
}

void check_position(const Vec3& p, const std::string& field) {
  if (!p.allFinite()) {
    throw InvalidInput(field + " = " + vector_text(p) + " has a non-finite value");
  }
  if (p.cwiseAbs().maxCoeff() > kMaxLengthM) {
    throw InvalidInput(field + " = " + vector_text(p) + " is more than " +
                       format_number(kMaxLengthM) + " m from the tip");
  }
}

void check_size(double value, const std::string& field) {
  if (!(value > 0.0) || !std::isfinite(value)) {
    throw InvalidInput(field + " = " + format_number(value) + " must be positive and finite");
  }
  if (value > kMaxLengthM) {
    throw InvalidInput(field + " = " + format_number(value) + " is more than " +
                       format_number(kMaxLengthM) + " m");
  }
}

void check(const BoxShape& box) {
  check_position(box.centre_m, "payload.shape.box.centre_m");
  for (int i = 0; i < 3; ++i) {
    check_size(box.half_extents_m[i],
               "payload.shape.box.half_extents_m[" + std::to_string(i) + "]");
  }
  if (!box.R_EB.allFinite()) {
    throw InvalidInput("payload.shape.box.R_EB has a non-finite value");
  }
  const double orthonormality =
      (box.R_EB.transpose() * box.R_EB - Mat3::Identity()).cwiseAbs().maxCoeff();
  if (orthonormality > kRotationTolerance || box.R_EB.determinant() < 0.0) {
    throw InvalidInput(
        "payload.shape.box.R_EB is not a rotation: |R^T R - I| = " + format_number(orthonormality) +
        ", det = " + format_number(box.R_EB.determinant()) + " (needs at most " +
        format_number(kRotationTolerance) + " and +1)");
  }
}

void check(const CylinderShape& cylinder) {
  check_position(cylinder.centre_m, "payload.shape.cylinder.centre_m");
  if (!cylinder.axis.allFinite() || !(cylinder.axis.norm() > 0.0)) {
    throw InvalidInput("payload.shape.cylinder.axis = " + vector_text(cylinder.axis) +
                       " must be a non-zero finite direction");
  }
  check_size(cylinder.radius_m, "payload.shape.cylinder.radius_m");
  check_size(cylinder.half_length_m, "payload.shape.cylinder.half_length_m");
}

void check(const SphereShape& sphere) {
  check_position(sphere.centre_m, "payload.shape.sphere.centre_m");
  check_size(sphere.radius_m, "payload.shape.sphere.radius_m");
}

void check(const HullShape& hull) {
  const std::size_t count = hull.points_m.size();
  if (count < 1 || count > kMaxHullPoints) {
    throw InvalidInput("payload.shape.hull.points_m has " + std::to_string(count) +
                       " points; a hull needs 1 to " + std::to_string(kMaxHullPoints));
  }
  for (std::size_t i = 0; i < count; ++i) {
    check_position(hull.points_m[i], "payload.shape.hull.points_m[" + std::to_string(i) + "]");
  }
}

// Sign of a unit vector's component, 0 within the tie tolerance.
double tie_sign(double component) {
  if (component > kLeadingPointTieTolerance) return 1.0;
  if (component < -kLeadingPointTieTolerance) return -1.0;
  return 0.0;
}

Vec3 support(const BoxShape& box, const Vec3& u_E) {
  const Vec3 u_B = box.R_EB.transpose() * u_E;
  const Vec3 sign(tie_sign(u_B.x()), tie_sign(u_B.y()), tie_sign(u_B.z()));
  return box.centre_m + box.R_EB * sign.cwiseProduct(box.half_extents_m);
}

Vec3 support(const CylinderShape& cylinder, const Vec3& u_E) {
  const Vec3 axis = cylinder.axis.normalized();
  const double along = axis.dot(u_E);
  const Vec3 across = u_E - along * axis;
  const double across_norm = across.norm();
  Vec3 p = cylinder.centre_m + tie_sign(along) * cylinder.half_length_m * axis;
  if (across_norm > kLeadingPointTieTolerance) p += (cylinder.radius_m / across_norm) * across;
  return p;
}

Vec3 support(const SphereShape& sphere, const Vec3& u_E) {
  return sphere.centre_m + sphere.radius_m * u_E;
}

Vec3 support(const HullShape& hull, const Vec3& u_E) {
  if (hull.points_m.empty()) {
    throw InvalidInput("payload.shape.hull.points_m has 0 points; a hull needs 1 to " +
                       std::to_string(kMaxHullPoints));
  }
  double farthest = -std::numeric_limits<double>::infinity();
  double scale = 0.0;
  for (const Vec3& p : hull.points_m) {
    farthest = std::max(farthest, p.dot(u_E));
    scale = std::max(scale, p.cwiseAbs().maxCoeff());
  }
  const double threshold = farthest - kLeadingPointTieTolerance * scale;
  Vec3 sum = Vec3::Zero();
  int tied = 0;
  for (const Vec3& p : hull.points_m) {
    if (p.dot(u_E) >= threshold) {
      sum += p;
      ++tied;
    }
  }
  return sum / static_cast<double>(tied);
}

}  // namespace

Mat3 rotation_from_rpy(const Vec3& rpy_rad) {
  return (Eigen::AngleAxisd(rpy_rad.z(), Vec3::UnitZ()) *
          Eigen::AngleAxisd(rpy_rad.y(), Vec3::UnitY()) *
          Eigen::AngleAxisd(rpy_rad.x(), Vec3::UnitX()))
      .toRotationMatrix();
}

Vec3 rpy_from_rotation(const Mat3& R) {
  const double pitch = std::asin(std::clamp(-R(2, 0), -1.0, 1.0));
  if (std::abs(R(2, 0)) < 1.0 - 1e-12) {
    return {std::atan2(R(2, 1), R(2, 2)), pitch, std::atan2(R(1, 0), R(0, 0))};
  }
  // Gimbal lock: only roll - yaw (pitch = +pi/2) or roll + yaw (pitch = -pi/2) is determined.
  return {std::atan2(-R(1, 2), R(1, 1)), pitch, 0.0};
}

void validate_payload_shape(const PayloadShape& shape) {
  std::visit([](const auto& geometry) { check(geometry); }, shape.geometry);
}

Vec3 leading_point(const PayloadShape& shape, const Mat3& R_WE, const Vec3& u_W) {
  const double length = u_W.norm();
  if (!(length > 0.0) || !std::isfinite(length)) {
    throw InvalidInput("u = " + vector_text(u_W) + " must be a non-zero finite direction");
  }
  const Vec3 u_E = R_WE.transpose() * (u_W / length);
  return std::visit([&u_E](const auto& geometry) { return support(geometry, u_E); },
                    shape.geometry);
}

}  // namespace safetymap
