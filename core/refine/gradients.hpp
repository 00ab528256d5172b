#pragma once
// Analytic derivatives with respect to q of what the refinement optimises (docs/refine.md):
// dM/dq by differentiating the CRBA, dJ_WP/dq of a point Jacobian, dK_pseudo_P/dq, the inverse
// reflected mass s = u^T K_pseudo_P,vv u = 1 / m_u, the maximum velocities (through the LP's active
// set and the envelope theorem) and the rotation-error vector of a tool pose.
//
// Spatial vectors are those of core/dynamics: twists [v; w] of the body point at the world
// origin, wrenches [f; tau] about it, all in W axes.
#include <vector>

#include "core/dynamics/dynamics.hpp"
#include "core/velocity/velocity.hpp"

namespace safetymap {

/// Per-thread scratch for the derivatives of one Model (sized once).
struct GradientWorkspace {
  explicit GradientWorkspace(const Model& model);

  Mat6X S;                      // joint motion subspaces at the world origin (6 x n)
  std::vector<Mat6> Ic;         // composite spatial inertia of bodies j..n-1 (W origin, W axes)
  Mat6X F;                      // Ic_j S_j (6 x n)
  std::vector<MatX> dM_dq;      // dM/dq_k, k = 0..n-1 (n x n each)
  Mat6X J_WP;                   // point Jacobian of the last point_jacobian_derivative call
  std::vector<Mat6X> dJ_WP_dq;  // dJ_WP/dq_k (6 x n each)
  MatX Z;                       // scratch: M^-1 J_WP^T (n x 6)
  VecX g, y;                    // scratch: J_P,v^T u and M^-1 g
};

/// Motion subspaces S, composite inertias Ic and dM/dq into gws (armature is constant).
/// Needs forward_kinematics.
void mass_matrix_derivative(const Model& model, const Workspace& ws, GradientWorkspace& gws);

/// J_WP of the point P = p_EP (tip axes) and dJ_WP/dq into gws. Needs forward_kinematics
/// (and fills gws.S itself, so it can run without mass_matrix_derivative).
void point_jacobian_derivative(const Model& model, const Workspace& ws, const Vec3& p_EP,
                               GradientWorkspace& gws);

/// dK_pseudo_P/dq_k (n 6 x 6 matrices) for K_pseudo_P = J_WP M^-1 J_WP^T:
/// dK_pseudo_P = dJ Z + Z^T dJ^T - Z^T dM Z with Z = M^-1 J_WP^T.
/// Needs compute_dynamics; runs mass_matrix_derivative and point_jacobian_derivative.
void pseudo_kinetic_energy_derivative(const Model& model, Workspace& ws, GradientWorkspace& gws,
                                      const Vec3& p_EP, std::vector<Mat6>& dK_pseudo_dq);

struct MassGradient {
  double inverse_mass = 0.0;  // s = u^T K_pseudo_P,vv u (1/kg), smooth in q, 0 where unreachable
  VecX d_inverse_mass;        // ds/dq = 2 u^T dJ_P,v y - y^T dM y, y = M^-1 J_P,v^T u
  ReflectedMass mass;         // m_u exactly as core/dynamics computes it (map formula)
  VecX d_mass;                // dm_u/dq = -ds/dq / s^2 (zero where unreachable)
};

/// s, m_u and their gradients at P along the unit direction u (see unit_direction).
/// Needs compute_dynamics.
void reflected_mass_gradient(const Model& model, Workspace& ws, GradientWorkspace& gws,
                             const Vec3& p_EP, const Vec3& u, MassGradient& out);

struct VelocityGradient {
  VelocityResult result;  // the LP optimum at q (omega_zero or omega_free)
  VecX d_velocity;        // dv/dq = y^T (dJ/dq) qd* with y the LP dual of the active set
  bool smooth = false;    // false: degenerate active set or v = 0, d_velocity a one-sided guess
};

/// Gradient of the maximum velocity at P along u (kZero or kFree) by the envelope theorem:
/// with the free (non-saturated) joints F and the rows of the LP, the dual y solves
/// y^T [u; 0] = 1 and y^T J_F = 0; then dv/dq_k = y^T (dJ/dq_k) qd*. The value is piecewise
/// smooth: the gradient is exact wherever the saturated set does not change (docs/refine.md).
/// Needs forward_kinematics and tip_jacobian. Throws InvalidInput for kAxis.
void velocity_gradient(OmegaConstraint omega, const Model& model, const Workspace& ws,
                       GradientWorkspace& gws, VelocitySolver& solver, const Vec3& p_EP,
                       const Vec3& u, const Eigen::Ref<const VecX>& qd_max, VelocityGradient& out);

/// Rotation-error vector e = log(R_ref^T R) (rad, axis times angle in the axes of R_ref).
Vec3 rotation_error(const Mat3& R_ref, const Mat3& R);

/// de/dt = inverse_right_jacobian(e) R^T w_W for the error above (w_W: angular velocity of R).
Mat3 inverse_right_jacobian(const Vec3& e);

}  // namespace safetymap
