#pragma once
// Forward kinematics and geometric Jacobians: free functions f(model, workspace, q), writing
// the Workspace (core/model/workspace.hpp).
#include "core/model/workspace.hpp"

namespace safetymap {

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
