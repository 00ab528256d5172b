#pragma once
// The payload's shape in tip axes and its leading point along a motion direction: the support
// point of the shape, which turns with the flange (docs/physics.md section 7).
#include <cstddef>
#include <variant>
#include <vector>

#include "core/common/types.hpp"

namespace safetymap {

/// A box: centre, half-extents along its own axes, and R_EB, the box axes in tip axes (identity:
/// axis-aligned in tip axes). R_EB must be a rotation (orthonormal, determinant +1).
struct BoxShape {
  Vec3 centre_m = Vec3::Zero();
  Vec3 half_extents_m = Vec3::Zero();
  Mat3 R_EB = Mat3::Identity();
};

/// A solid cylinder: centre, axis direction (any non-zero length, normalised where used),
/// radius and half-length along the axis.
struct CylinderShape {
  Vec3 centre_m = Vec3::Zero();
  Vec3 axis = Vec3::UnitZ();
  double radius_m = 0.0;
  double half_length_m = 0.0;
};

struct SphereShape {
  Vec3 centre_m = Vec3::Zero();
  double radius_m = 0.0;
};

/// The convex hull of 1 to kMaxHullPoints points (a point or a segment is a valid hull).
struct HullShape {
  std::vector<Vec3> points_m;
};

inline constexpr std::size_t kMaxHullPoints = 1024;

/// One payload shape, all positions in tip axes from the tip origin.
struct PayloadShape {
  std::variant<BoxShape, CylinderShape, SphereShape, HullShape> geometry;
};

/// R = Rz(yaw) Ry(pitch) Rx(roll), the URDF rpy convention, from (roll, pitch, yaw).
Mat3 rotation_from_rpy(const Vec3& rpy_rad);

/// The inverse of rotation_from_rpy for a rotation: pitch in [-pi/2, pi/2], roll and yaw in
/// (-pi, pi]. Identity gives exactly zero; other rotations round-trip to about 1e-15.
Vec3 rpy_from_rotation(const Mat3& R);

/// Throws InvalidInput naming the field and value ("payload.shape.box.half_extents_m[1] = -0.1
/// must be positive and finite"): non-finite values, non-positive sizes, a box rotation that is
/// not a rotation (to 1e-9), a zero cylinder axis, lengths beyond kMaxLengthM, a hull of no
/// points or more than kMaxHullPoints.
void validate_payload_shape(const PayloadShape& shape);

/// Ties: a component of the unit direction (in box axes; along and across a cylinder's axis) of
/// at most this size counts as zero; a hull vertex whose dot product with the unit u_E falls short
/// of the largest by at most this times the largest |coordinate| of the hull's points counts as
/// equally far.
inline constexpr double kLeadingPointTieTolerance = 1e-12;

/// The leading point p_EP (tip axes, from the tip origin) of a validated shape for motion along
/// u_W (base axes, any non-zero length) with the tip at orientation R_WE: the point of the shape
/// farthest along u, i.e. the support point of the shape in direction u_E = R_WE^T u_W. Closed
/// forms: box, the corner given by the sign of u per box axis; sphere, centre + r u_E; cylinder,
/// the axial end given by the sign of u along the axis plus r times the direction of u's part
/// perpendicular to the axis; hull, the vertex of largest dot product. Where the farthest points
/// form a face, an edge or a rim (ties, see kLeadingPointTieTolerance), the tie is broken towards
/// the shape's centre: a box gives the centre of that face or edge, a cylinder the centre of its
/// end cap or the middle of its side line, a hull the mean of the tied vertices. Allocation-free.
/// R_WE is taken to be a rotation (not checked). Throws InvalidInput for a zero or non-finite u_W.
Vec3 leading_point(const PayloadShape& shape, const Mat3& R_WE, const Vec3& u_W);

}  // namespace safetymap
