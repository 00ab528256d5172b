#pragma once
// Inertia of a rigid body: mass, centre of mass and rotational inertia about the centre of mass.
#include "core/common/types.hpp"

namespace safetymap {

struct RigidInertia {
  double mass_kg = 0.0;
  Vec3 p_BCm = Vec3::Zero();   // centre of mass, in the body frame B
  Mat3 I_Cm_B = Mat3::Zero();  // rotational inertia about the centre of mass, B axes

  /// The same body seen from frame A, given the pose X_AB of B in A.
  RigidInertia transformed(const Pose& X_AB) const;
  /// Union of two rigid bodies expressed in the same frame.
  RigidInertia operator+(const RigidInertia& other) const;
};

}  // namespace safetymap
