#pragma once
// Forward kinematics and geometric Jacobians: free functions f(model, workspace, q).
#include <cstdint>
#include <vector>

#include "core/model/model.hpp"

namespace safetymap {

/// Per-thread scratch memory for one Model. Sized once; evaluating a configuration allocates
/// nothing. Not shared between threads.
struct Workspace {
  explicit Workspace(const Model& model);

  std::vector<Pose> X_WB;        // body frame of each dof in the world (base) frame
  Mat3X p_WJ;                    // joint origins, W axes (3 x n)
  Mat3X a_WJ;                    // joint axes, unit, W axes (3 x n)
  Pose X_WE;                     // tip frame
  Mat6X J_WE;                    // geometric Jacobian of the tip origin, rows [v; w], W axes
  MatX M;                        // joint-space inertia (n x n)
  MatX L;                        // Cholesky factor of M (lower)
  MatX Yt;                       // scratch: L^-1 J^T (n x 6)
  Mat6X F;                       // scratch: composite inertia times motion subspace (6 x n)
  Mat6 K_pseudo = Mat6::Zero();  // pseudo kinetic energy matrix J M^-1 J^T
  std::uint64_t mass_matrix_evaluations = 0;  // counts CRBA runs (for no-recompute proofs)
};

/// Throws std::logic_error unless ws was made for a model with model.dof() joints. Every
/// function here and in core/dynamics checks it once on entry (a mismatch would write past
/// the workspace's arrays).
void check_workspace(const Model& model, const Workspace& ws);

/// Poses of every body and the tip. q is checked (size, finite).
void forward_kinematics(const Model& model, Workspace& ws, const Eigen::Ref<const VecX>& q);

/// J_WE of the tip origin from the current forward kinematics (call forward_kinematics first).
void tip_jacobian(const Model& model, Workspace& ws);

/// Twist-shift matrix T(r_W) = [[I, -hat(r_W)], [0, I]], so that J_WP = T(r_W) J_WE for a
/// point P at offset r_W (W axes) from the tip origin.
Mat6 twist_shift(const Vec3& r_W);

/// Jacobian of a point P fixed on the tip body, given by p_EP (tip axes), into J_WP (6 x n).
void point_jacobian(const Workspace& ws, const Vec3& p_EP, Mat6X& J_WP);

}  // namespace safetymap
