#include "core/refine/gradients.hpp"

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <cassert>
#include <cmath>
#include <stdexcept>
#include <string>

#include "core/common/error.hpp"

namespace safetymap {
namespace {

// Spatial motion cross product m x n for twists [v; w]: [w x v' + v x w'; w x w'].
Vec6 cross_motion(const Vec6& m, const Vec6& n) {
  Vec6 out;
  out.head<3>() = m.tail<3>().cross(n.head<3>()) + m.head<3>().cross(n.tail<3>());
  out.tail<3>() = m.tail<3>().cross(n.tail<3>());
  return out;
}

// Spatial force cross product m x* f for a wrench [f; tau]: [w x f; w x tau + v x f].
Vec6 cross_force(const Vec6& m, const Vec6& f) {
  Vec6 out;
  out.head<3>() = m.tail<3>().cross(f.head<3>());
  out.tail<3>() = m.tail<3>().cross(f.tail<3>()) + m.head<3>().cross(f.head<3>());
  return out;
}

// Spatial inertia of a body at the world origin, W axes: [[m I, -m hat(c)], [m hat(c), I_O]].
Mat6 world_inertia(const RigidInertia& body, const Pose& X_WB) {
  const Vec3 c_W = X_WB.apply(body.p_BCm);
  const Mat3 C = hat(c_W);
  Mat6 I;
  I.topLeftCorner<3, 3>() = body.mass_kg * Mat3::Identity();
  I.topRightCorner<3, 3>() = -body.mass_kg * C;
  I.bottomLeftCorner<3, 3>() = body.mass_kg * C;
  I.bottomRightCorner<3, 3>() =
      X_WB.R * body.I_Cm_B * X_WB.R.transpose() + body.mass_kg * C.transpose() * C;
  return I;
}

void motion_subspaces(const Model& model, const Workspace& ws, GradientWorkspace& gws) {
  for (int i = 0; i < model.dof(); ++i) {
    const Vec3 a = ws.a_WJ.col(i);
    if (model.dof_at(i).type == JointType::kRevolute) {
      gws.S.col(i) << Vec3(ws.p_WJ.col(i)).cross(a), a;
    } else {
      gws.S.col(i) << a, Vec3::Zero();
    }
  }
}

// y = M^-1 b with the Cholesky factor L of ws (lower).
void solve_mass(const Workspace& ws, const Eigen::Ref<const VecX>& b, VecX& y) {
  y = b;
  ws.L.triangularView<Eigen::Lower>().solveInPlace(y);
  ws.L.triangularView<Eigen::Lower>().transpose().solveInPlace(y);
}

// Throws like check_workspace for a GradientWorkspace (or Workspace) of another model.
void check_workspaces(const Model& model, const Workspace& ws, const GradientWorkspace& gws) {
  check_workspace(model, ws);
  const Eigen::Index n = model.dof();
  if (gws.S.cols() != n || gws.F.cols() != n || static_cast<Eigen::Index>(gws.Ic.size()) != n ||
      static_cast<Eigen::Index>(gws.dM_dq.size()) != n || gws.J_WP.cols() != n ||
      static_cast<Eigen::Index>(gws.dJ_WP_dq.size()) != n || gws.Z.rows() != n ||
      gws.g.size() != n || gws.y.size() != n) {
    throw std::logic_error("gradient workspace sized for " + std::to_string(gws.S.cols()) +
                           " joints used with model '" + model.name() + "' of " +
                           std::to_string(n) + " joints");
  }
}

}  // namespace

GradientWorkspace::GradientWorkspace(const Model& model) {
  const int n = model.dof();
  S.setZero(6, n);
  Ic.assign(static_cast<std::size_t>(n), Mat6::Zero());
  F.setZero(6, n);
  dM_dq.assign(static_cast<std::size_t>(n), MatX::Zero(n, n));
  J_WP.setZero(6, n);
  dJ_WP_dq.assign(static_cast<std::size_t>(n), Mat6X::Zero(6, n));
  Z.setZero(n, 6);
  g.setZero(n);
  y.setZero(n);
}

void mass_matrix_derivative(const Model& model, const Workspace& ws, GradientWorkspace& gws) {
  check_workspaces(model, ws, gws);
  const int n = model.dof();
  motion_subspaces(model, ws, gws);
  Mat6 composite = Mat6::Zero();
  for (int j = n - 1; j >= 0; --j) {
    composite += world_inertia(model.dof_at(j).body, ws.X_WB[static_cast<std::size_t>(j)]);
    gws.Ic[static_cast<std::size_t>(j)] = composite;
    gws.F.col(j) = composite * gws.S.col(j);
  }
  // M_ij = S_i^T Ic_j S_j (i <= j). Joint k moves S_m (m > k) and bodies m >= k with the twist
  // S_k, so dS_m = S_k x S_m and dI = S_k x* I - I S_k x. M_ij is invariant for k <= i; for
  // i < k <= j: dM_ij = S_i^T (S_k x* F_j); for k > j: dM_ij = S_i^T (S_k x* (Ic_k S_j)) -
  // S_i^T Ic_k (S_k x S_j).
  // Both cases are S_i . W_jk with W_jk independent of i.
  for (MatX& d : gws.dM_dq) d.setZero();
  for (int k = 1; k < n; ++k) {
    const Vec6 S_k = gws.S.col(k);
    const Mat6& I_k = gws.Ic[static_cast<std::size_t>(k)];
    MatX& dM = gws.dM_dq[static_cast<std::size_t>(k)];
    for (int j = 0; j < n; ++j) {
      const Vec6 S_j = gws.S.col(j);
      const Vec6 W = k <= j ? cross_force(S_k, gws.F.col(j))
                            : Vec6(cross_force(S_k, I_k * S_j) - I_k * cross_motion(S_k, S_j));
      for (int i = 0; i < std::min(k, j + 1); ++i) {
        const double value = gws.S.col(i).dot(W);
        dM(i, j) = value;
        dM(j, i) = value;
      }
    }
  }
}

void point_jacobian_derivative(const Model& model, const Workspace& ws, const Vec3& p_EP,
                               GradientWorkspace& gws) {
  check_workspaces(model, ws, gws);
  const int n = model.dof();
  motion_subspaces(model, ws, gws);
  const Vec3 p_WP = ws.X_WE.apply(p_EP);
  // Column i of J_WP is the twist S_i seen at P: [S_v + S_w x p_WP; S_w].
  for (int i = 0; i < n; ++i) {
    const Vec6 S_i = gws.S.col(i);
    gws.J_WP.col(i) << S_i.head<3>() + S_i.tail<3>().cross(p_WP), S_i.tail<3>();
  }
  // dS_i/dq_k = S_k x S_i for k < i (0 otherwise); dp_WP/dq_k = J_P,v column k.
  for (int k = 0; k < n; ++k) {
    const Vec6 S_k = gws.S.col(k);
    const Vec3 dp_WP = gws.J_WP.col(k).head<3>();
    Mat6X& dJ = gws.dJ_WP_dq[static_cast<std::size_t>(k)];
    for (int i = 0; i < n; ++i) {
      const Vec6 S_i = gws.S.col(i);
      const Vec6 dS_i = k < i ? cross_motion(S_k, S_i) : Vec6::Zero();
      dJ.col(i) << dS_i.head<3>() + dS_i.tail<3>().cross(p_WP) + S_i.tail<3>().cross(dp_WP),
          dS_i.tail<3>();
    }
  }
}

void pseudo_kinetic_energy_derivative(const Model& model, Workspace& ws, GradientWorkspace& gws,
                                      const Vec3& p_EP, std::vector<Mat6>& dK_pseudo_dq) {
  const int n = model.dof();
  mass_matrix_derivative(model, ws, gws);
  point_jacobian_derivative(model, ws, p_EP, gws);
  gws.Z = gws.J_WP.transpose();
  ws.L.triangularView<Eigen::Lower>().solveInPlace(gws.Z);
  ws.L.triangularView<Eigen::Lower>().transpose().solveInPlace(gws.Z);
  dK_pseudo_dq.resize(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    const Mat6X& dJ = gws.dJ_WP_dq[static_cast<std::size_t>(k)];
    const Mat6 A = dJ * gws.Z;
    dK_pseudo_dq[static_cast<std::size_t>(k)] =
        A + A.transpose() - gws.Z.transpose() * gws.dM_dq[static_cast<std::size_t>(k)] * gws.Z;
  }
}

void reflected_mass_gradient(const Model& model, Workspace& ws, GradientWorkspace& gws,
                             const Vec3& p_EP, const Vec3& u, MassGradient& out) {
  assert(std::abs(u.norm() - 1.0) < 1e-9);
  const int n = model.dof();
  mass_matrix_derivative(model, ws, gws);
  point_jacobian_derivative(model, ws, p_EP, gws);
  gws.g.noalias() = gws.J_WP.topRows<3>().transpose() * u;
  solve_mass(ws, gws.g, gws.y);
  out.inverse_mass = gws.g.dot(gws.y);
  out.d_inverse_mass.resize(n);
  for (int k = 0; k < n; ++k) {
    const Mat6X& dJ = gws.dJ_WP_dq[static_cast<std::size_t>(k)];
    const MatX& dM = gws.dM_dq[static_cast<std::size_t>(k)];
    out.d_inverse_mass[k] = 2.0 * u.dot(dJ.topRows<3>() * gws.y) - gws.y.dot(dM * gws.y);
  }
  // The reported mass uses the map's own formula, so that it compares bit for bit.
  const Mat6 K_pseudo_P = shift_pseudo_kinetic_energy(ws.K_pseudo, ws.X_WE.R * p_EP);
  out.mass = reflected_mass(K_pseudo_P, u);
  if (out.mass.reachable) {
    out.d_mass = -out.d_inverse_mass / (out.inverse_mass * out.inverse_mass);
  } else {
    out.d_mass.setZero(n);
  }
}

void velocity_gradient(OmegaConstraint omega, const Model& model, const Workspace& ws,
                       GradientWorkspace& gws, VelocitySolver& solver, const Vec3& p_EP,
                       const Vec3& u, const Eigen::Ref<const VecX>& qd_max, VelocityGradient& out) {
  if (omega == OmegaConstraint::kAxis) {
    throw InvalidInput("velocity_gradient: omega = axis is not supported (zero or free only)");
  }
  const int n = model.dof();
  point_jacobian_derivative(model, ws, p_EP, gws);
  out.result = solver.solve(omega, gws.J_WP, qd_max, u);
  out.d_velocity.setZero(n);
  out.smooth = false;
  if (out.result.status == VelocityStatus::kInvalidInput ||
      out.result.status == VelocityStatus::kNumericalFailure) {
    throw InvalidInput("velocity_gradient: " + out.result.message);
  }
  if (!out.result.ok()) return;  // v = 0: a kink (max of 0 and the LP value)
  const int rows = omega == OmegaConstraint::kZero ? 6 : 3;
  // Columns of B: the v column [u; 0] and the free joints' columns; B^T y = e_0.
  std::vector<int> free;
  std::vector<char> saturated(static_cast<std::size_t>(n), 0);
  for (int j : out.result.saturated()) saturated[static_cast<std::size_t>(j)] = 1;
  for (int j = 0; j < n; ++j) {
    if (!saturated[static_cast<std::size_t>(j)]) free.push_back(j);
  }
  MatX B(rows, 1 + static_cast<int>(free.size()));
  B.col(0).setZero();
  B.col(0).head<3>() = u;
  for (std::size_t c = 0; c < free.size(); ++c)
    B.col(1 + static_cast<int>(c)) = gws.J_WP.col(free[c]).head(rows);
  VecX e0 = VecX::Zero(B.cols());
  e0[0] = 1.0;
  const Eigen::CompleteOrthogonalDecomposition<MatX> cod(B.transpose());
  const VecX y = cod.solve(e0);
  const double residual = (B.transpose() * y - e0).norm();
  // Non-degenerate vertex: as many free variables as independent rows and a consistent dual.
  out.smooth = cod.rank() == B.cols() && residual < 1e-9;
  const VecX& qd = out.result.joint_velocity;
  for (int k = 0; k < n; ++k) {
    const Mat6X& dJ = gws.dJ_WP_dq[static_cast<std::size_t>(k)];
    out.d_velocity[k] = y.dot(dJ.topRows(rows) * qd);
  }
}

Vec3 rotation_error(const Mat3& R_ref, const Mat3& R) {
  Eigen::Quaterniond q(R_ref.transpose() * R);
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  const Vec3 v = q.vec();
  const double s = v.norm();
  if (s < 1e-300) return Vec3::Zero();
  return (2.0 * std::atan2(s, q.w()) / s) * v;  // small angles: ~2 v / w, no cancellation
}

Mat3 inverse_right_jacobian(const Vec3& e) {
  const double theta = e.norm();
  const Mat3 E = hat(e);
  // J_r^-1 = I + E/2 + (1/theta^2 - (1 + cos)/(2 theta sin)) E^2; the coefficient -> 1/12.
  const double c = theta < 1e-4 ? 1.0 / 12.0 + theta * theta / 720.0
                                : 1.0 / (theta * theta) -
                                      (1.0 + std::cos(theta)) / (2.0 * theta * std::sin(theta));
  return Mat3::Identity() + 0.5 * E + c * E * E;
}

}  // namespace safetymap
