#include "core/dynamics/dynamics.hpp"

#include <cassert>
#include <cmath>

#include "core/common/error.hpp"
#include "core/common/simd.hpp"

namespace safetymap {
namespace {

// Spatial inertia about the world origin in W axes, stored as mass m, first moment h = m c_W and
// rotational inertia I_O. Applied to a twist [v; w] at the origin: [m v - h x w; h x v + I_O w].
struct WorldInertia {
  double m = 0.0;
  Vec3 h = Vec3::Zero();
  Mat3 I_O = Mat3::Zero();

  Vec6 apply(const Vec6& twist) const {
    const Vec3 v = twist.head<3>();
    const Vec3 w = twist.tail<3>();
    Vec6 f;
    f.head<3>() = m * v - h.cross(w);
    f.tail<3>() = h.cross(v) + I_O * w;
    return f;
  }
};

WorldInertia to_world(const RigidInertia& body, const Pose& X_WB) {
  const Vec3 c_W = X_WB.apply(body.p_BCm);
  WorldInertia out;
  out.m = body.mass_kg;
  out.h = body.mass_kg * c_W;
  // I_O = R I R^T + m (|c|^2 1 - c c^T), symmetric: its upper triangle, mirrored.
  const Mat3 RI = X_WB.R * body.I_Cm_B;
  const double c2 = c_W.squaredNorm();
  SM_UNROLL
  for (int a = 0; a < 3; ++a) {
    SM_UNROLL
    for (int b = a; b < 3; ++b) {
      const double rotated =
          RI(a, 0) * X_WB.R(b, 0) + RI(a, 1) * X_WB.R(b, 1) + RI(a, 2) * X_WB.R(b, 2);
      const double shifted = ((a == b ? c2 : 0.0) - c_W[a] * c_W[b]) * body.mass_kg;
      out.I_O(a, b) = rotated + shifted;
      out.I_O(b, a) = out.I_O(a, b);
    }
  }
  return out;
}

}  // namespace

namespace {

// CRBA for n = kN joints known at compile time (kN > 0: the loops unroll) or at run time (kN = 0),
// the same operations in the same order either way; [[gnu::flatten]] inlines Eigen's fixed-size
// products (at -O2 many stay calls).
template <int kN>
[[gnu::flatten]] void composite_rigid_body(const Model& model, Workspace& ws, int n_at_run_time) {
  const int n = kN > 0 ? kN : n_at_run_time;
  double* M = ws.M.data();  // column-major n x n
  const auto at = [stride = n](int i, int j) { return j * stride + i; };
  // Composite inertias from the tip inwards; F_j = Ic_j S_j with S_j the joint's motion
  // subspace at the world origin.
  WorldInertia composite;
  SM_UNROLL
  for (int j = n - 1; j >= 0; --j) {
    const WorldInertia body = to_world(model.dof_at(j).body, ws.X_WB[static_cast<std::size_t>(j)]);
    composite.m += body.m;
    composite.h += body.h;
    composite.I_O += body.I_O;
    const Vec3 a = ws.a_WJ.col(j);
    Vec6 S;
    if (model.dof_at(j).type == JointType::kRevolute) {
      S << Vec3(ws.p_WJ.col(j)).cross(a), a;
    } else {
      S << a, Vec3::Zero();
    }
    ws.F.col(j) = composite.apply(S);
    // M_ij = S_i^T F_j for i <= j; S_i is rebuilt below from the same kinematics.
    M[at(j, j)] = S.dot(ws.F.col(j)) + model.dof_at(j).armature;
  }
  SM_UNROLL
  for (int i = 0; i < n; ++i) {
    const Vec3 a = ws.a_WJ.col(i);
    Vec6 S_i;
    if (model.dof_at(i).type == JointType::kRevolute) {
      S_i << Vec3(ws.p_WJ.col(i)).cross(a), a;
    } else {
      S_i << a, Vec3::Zero();
    }
    SM_UNROLL
    for (int j = i + 1; j < n; ++j) {
      const double value = S_i.dot(ws.F.col(j));
      M[at(i, j)] = value;
      M[at(j, i)] = value;
    }
  }
}

}  // namespace

void mass_matrix(const Model& model, Workspace& ws) {
  check_workspace(model, ws);
  const int n = model.dof();
  ++ws.mass_matrix_evaluations;
  if (n == 6) {
    composite_rigid_body<6>(model, ws, n);
  } else if (n == 7) {
    composite_rigid_body<7>(model, ws, n);
  } else {
    composite_rigid_body<0>(model, ws, n);
  }
}

namespace {

// Cholesky M = L L^T, Yt = L^-1 J^T by forward substitution and K_pseudo = Yt^T Yt, for n = kN
// joints known at compile time (kN > 0: the loops unroll) or at run time (kN = 0); the same
// operations in the same order either way. Hand-written so that small dynamic sizes never reach
// Eigen's blocked (allocating) kernels; every loop unrolled (SM_UNROLL: with kN > 0, straight-line
// code). False if M is not positive definite.
// Clang cannot unroll the run-time-sized instance's outer loop (it has an early exit) and says so
// under -Werror; GCC unrolls what it can without a word.
#if defined(__clang__)
#pragma clang diagnostic push
#pragma clang diagnostic ignored "-Wpass-failed"
#endif
template <int kN>
[[gnu::flatten]] bool project_through_cholesky(Workspace& ws, Eigen::Index n_at_run_time) {
  const Eigen::Index n = kN > 0 ? kN : n_at_run_time;
  // Column-major n x n (M, L), n x 6 (Yt) and 6 x n (J_WE), indexed directly: with kN > 0 every
  // offset is a constant.
  const double* M = ws.M.data();
  double* L = ws.L.data();
  double* Yt = ws.Yt.data();
  const double* J = ws.J_WE.data();
  const auto at = [stride = n](Eigen::Index i, Eigen::Index j) { return j * stride + i; };
  SM_UNROLL
  for (Eigen::Index j = 0; j < n; ++j) {
    double d = M[at(j, j)];
    SM_UNROLL
    for (Eigen::Index k = 0; k < j; ++k) d -= L[at(j, k)] * L[at(j, k)];
    if (!(d > 0.0) || !std::isfinite(d)) return false;
    const double l_jj = std::sqrt(d);
    L[at(j, j)] = l_jj;
    SM_UNROLL
    for (Eigen::Index i = j + 1; i < n; ++i) {
      double s = M[at(i, j)];
      SM_UNROLL
      for (Eigen::Index k = 0; k < j; ++k) s -= L[at(i, k)] * L[at(j, k)];
      L[at(i, j)] = s / l_jj;
    }
  }
  SM_UNROLL
  for (int c = 0; c < 6; ++c) {
    SM_UNROLL
    for (Eigen::Index i = 0; i < n; ++i) {
      double s = J[i * 6 + c];
      SM_UNROLL
      for (Eigen::Index k = 0; k < i; ++k) s -= L[at(i, k)] * Yt[at(k, c)];
      Yt[at(i, c)] = s / L[at(i, i)];
    }
  }
  SM_UNROLL
  for (int a = 0; a < 6; ++a) {
    SM_UNROLL
    for (int b = a; b < 6; ++b) {
      double s = 0.0;
      SM_UNROLL
      for (Eigen::Index i = 0; i < n; ++i) s += Yt[at(i, a)] * Yt[at(i, b)];
      ws.K_pseudo(a, b) = s;
      ws.K_pseudo(b, a) = s;
    }
  }
  return true;
}
#if defined(__clang__)
#pragma clang diagnostic pop
#endif

}  // namespace

void pseudo_kinetic_energy(const Model& model, Workspace& ws) {
  check_workspace(model, ws);
  const Eigen::Index n = ws.M.rows();
  const bool positive_definite = n == 6   ? project_through_cholesky<6>(ws, n)
                                 : n == 7 ? project_through_cholesky<7>(ws, n)
                                          : project_through_cholesky<0>(ws, n);
  if (!positive_definite) {
    throw NotApplicable("the mass matrix of '" + model.name() +
                        "' is not positive definite at this configuration (a joint moves no "
                        "inertia; add link inertials or an armature override)");
  }
}

void compute_dynamics(const Model& model, Workspace& ws, const Eigen::Ref<const VecX>& q) {
  forward_kinematics(model, ws, q);
  tip_jacobian(model, ws);
  mass_matrix(model, ws);
  pseudo_kinetic_energy(model, ws);
}

Vec3 unit_direction(const Vec3& u, const char* field) {
  const auto given = [&] {
    return std::string(field) + " = (" + format_number(u.x()) + ", " + format_number(u.y()) + ", " +
           format_number(u.z()) + ")";
  };
  if (!u.allFinite() || u.cwiseAbs().maxCoeff() == 0.0) {
    throw InvalidInput(given() + " must be a finite non-zero vector");
  }
  const double norm = u.stableNorm();
  if (std::isinf(norm)) {
    // The length itself is beyond the largest double: scale by the largest component first.
    const Vec3 scaled = u / u.cwiseAbs().maxCoeff();
    return scaled / scaled.norm();
  }
  if (!(norm > kMinDirectionLength)) {
    throw InvalidInput(given() + ": its length is below " + format_number(kMinDirectionLength) +
                       ", too short to give a direction");
  }
  return u / norm;
}

Mat6 shift_pseudo_kinetic_energy(const Mat6& K_pseudo, const Vec3& r_W) {
  const Mat6 T = twist_shift(r_W);
  return T * K_pseudo * T.transpose();
}

namespace {

// X hat(r), column by column: X (r x e_k).
Mat3 times_hat(const Mat3& X, const Vec3& r) {
  Mat3 out;
  out.col(0) = r.z() * X.col(1) - r.y() * X.col(2);
  out.col(1) = r.x() * X.col(2) - r.z() * X.col(0);
  out.col(2) = r.y() * X.col(0) - r.x() * X.col(1);
  return out;
}

}  // namespace

[[gnu::flatten]] Mat3 translational_block_at(const Mat6& K_pseudo, const Vec3& r_W) {
  const Mat3 K_vv = K_pseudo.topLeftCorner<3, 3>();
  if (r_W.isZero(0.0)) return K_vv;
  // With H = hat(r_W), A = K_vw H and B = K_ww H: K_wv = K_vw^T gives H K_wv = -A^T, so the block
  // is K_vv + A + A^T - H B (H B row by row, from the rows of hat(r_W)).
  const Mat3 A = times_hat(K_pseudo.topRightCorner<3, 3>(), r_W);
  const Mat3 B = times_hat(K_pseudo.bottomRightCorner<3, 3>(), r_W);
  Mat3 HB;
  HB.row(0) = r_W.y() * B.row(2) - r_W.z() * B.row(1);
  HB.row(1) = r_W.z() * B.row(0) - r_W.x() * B.row(2);
  HB.row(2) = r_W.x() * B.row(1) - r_W.y() * B.row(0);
  return K_vv + A + A.transpose() - HB;
}

ReflectedMass reflected_mass(const Mat6& K_pseudo_P, const Vec3& u) {
  return reflected_mass_of_block(K_pseudo_P.topLeftCorner<3, 3>(), u);
}

ReflectedMass reflected_mass_of_block(const Mat3& K_pseudo_vv, const Vec3& u) {
  assert(std::abs(u.norm() - 1.0) < 1e-9);
  const double denominator = u.dot(K_pseudo_vv * u);
  const double scale = K_pseudo_vv.cwiseAbs().maxCoeff();
  if (!(scale > 0.0) || denominator <= kUnreachableRelTol * scale) {
    return {std::numeric_limits<double>::infinity(), false};
  }
  return {1.0 / denominator, true};
}

}  // namespace safetymap
