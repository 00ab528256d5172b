#include "core/model/rigid_inertia.hpp"

namespace safetymap {

RigidInertia RigidInertia::transformed(const Pose& X_AB) const {
  return {mass_kg, X_AB.apply(p_BCm), X_AB.R * I_Cm_B * X_AB.R.transpose()};
}

RigidInertia RigidInertia::operator+(const RigidInertia& other) const {
  const double mass = mass_kg + other.mass_kg;
  RigidInertia sum;
  sum.mass_kg = mass;
  sum.p_BCm = mass > 0.0 ? Vec3((mass_kg * p_BCm + other.mass_kg * other.p_BCm) / mass)
                         : Vec3(0.5 * (p_BCm + other.p_BCm));
  // Parallel-axis shift of each part to the common centre of mass.
  auto shifted = [&](const RigidInertia& part) {
    const Vec3 d = part.p_BCm - sum.p_BCm;
    return Mat3(part.I_Cm_B +
                part.mass_kg * (d.squaredNorm() * Mat3::Identity() - d * d.transpose()));
  };
  sum.I_Cm_B = shifted(*this) + shifted(other);
  return sum;
}

}  // namespace safetymap
