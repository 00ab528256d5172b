#pragma once
// Joint-space inertia (CRBA), pseudo kinetic energy matrix and reflected mass.
#include "core/kinematics/kinematics.hpp"

namespace safetymap {

/// M(q) by the Composite Rigid Body Algorithm, armature included, into ws.M.
/// Needs forward_kinematics first.
void mass_matrix(const Model& model, Workspace& ws);

/// K_pseudo = J M^-1 J^T by a Cholesky solve into ws.K_pseudo. Needs tip_jacobian and mass_matrix
/// first. Throws NotApplicable if M is not positive definite (a massless chain).
void pseudo_kinetic_energy(const Model& model, Workspace& ws);

/// forward_kinematics + tip_jacobian + mass_matrix + pseudo_kinetic_energy.
void compute_dynamics(const Model& model, Workspace& ws, const Eigen::Ref<const VecX>& q);

struct ReflectedMass {
  double mass_kg = 0.0;    // +infinity when the direction is not reachable
  bool reachable = false;  // false when u^T K_pseudo_vv u vanishes (relative to |K_pseudo|)
};

/// Relative threshold under which u^T K_pseudo_vv u counts as zero: denominator <= tol *
/// max|K_pseudo_vv|.
inline constexpr double kUnreachableRelTol = 1e-12;

/// The shortest vector unit_direction() accepts.
inline constexpr double kMinDirectionLength = 1e-12;

/// Normalises u (without overflow for any finite components). Throws InvalidInput naming
/// `field` and u as given for a zero, non-finite or shorter than kMinDirectionLength vector.
Vec3 unit_direction(const Vec3& u, const char* field = "u");

/// K_pseudo_P = T(r_W) K_pseudo T(r_W)^T for a point at offset r_W (W axes) from the tip origin.
Mat6 shift_pseudo_kinetic_energy(const Mat6& K_pseudo, const Vec3& r_W);

/// The translational block of shift_pseudo_kinetic_energy(K_pseudo, r_W) alone, without the 6x6
/// products: K_vv + K_vw H - H K_wv - H K_ww H with H = hat(r_W) (K_pseudo symmetric).
Mat3 translational_block_at(const Mat6& K_pseudo, const Vec3& r_W);

/// m_u = 1 / (u^T K_pseudo_vv u) for the translational block of K_pseudo at the point of interest.
/// u must be a unit vector (see unit_direction).
ReflectedMass reflected_mass(const Mat6& K_pseudo_P, const Vec3& u);
/// The same from the translational block K_pseudo_vv alone (translational_block_at).
ReflectedMass reflected_mass_of_block(const Mat3& K_pseudo_vv, const Vec3& u);

}  // namespace safetymap
