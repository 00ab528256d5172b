#pragma once
// The per-thread scratch of one Model, beside it (as Pinocchio keeps Data beside Model): what
// kinematics and dynamics (core/kinematics, core/dynamics) write for one configuration.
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
/// function in core/kinematics and core/dynamics checks it once on entry (a mismatch would write
/// past the workspace's arrays).
void check_workspace(const Model& model, const Workspace& ws);

}  // namespace safetymap
