#include "core/payload/payload.hpp"

#include <cmath>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "core/common/error.hpp"

namespace safetymap {
namespace {

void require_invertible_X(const Mat6& X, int dof, const char* method) {
  if (dof < 6) {
    throw NotApplicable(std::string(method) + " needs Lambda = X^-1, which does not exist for a "
                        "robot with " + std::to_string(dof) + " joints (n < 6); use exact");
  }
  const Eigen::SelfAdjointEigenSolver<Mat6> eig(X, Eigen::EigenvaluesOnly);
  const double largest = eig.eigenvalues().maxCoeff();
  if (!(largest > 0.0) || eig.eigenvalues().minCoeff() <= 1e-12 * largest) {
    throw NotApplicable(std::string(method) +
                        " needs Lambda = X^-1, but X is singular at this configuration "
                        "(condition number above 1e12); use exact");
  }
}

Mat6 lambda_of(const Mat6& X) { return X.llt().solve(Mat6::Identity()); }

ReflectedMass mass_from_vv(const Mat3& X_vv, const Vec3& u) {
  Mat6 X = Mat6::Zero();
  X.topLeftCorner<3, 3>() = X_vv;
  return reflected_mass(X, u);
}

}  // namespace

Mat3 inertia_from_components(double ixx, double iyy, double izz, double ixy, double ixz,
                             double iyz) {
  Mat3 I;
  I << ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz;
  return I;
}

std::vector<std::string> validate_payload(const Payload& payload) {
  if (!std::isfinite(payload.mass_kg) || payload.mass_kg <= 0.0) {
    throw InvalidInput("payload.mass_kg = " + format_number(payload.mass_kg) +
                       " must be positive and finite");
  }
  if (!payload.p_ECm.allFinite()) {
    throw InvalidInput("payload.com_m has a non-finite value");
  }
  if (!payload.I_Cm_E.allFinite()) {
    throw InvalidInput("payload.inertia_kgm2 has a non-finite value");
  }
  // Bounds beyond any payload (model.hpp), so that no product of them overflows.
  if (payload.mass_kg > kMaxMassKg) {
    throw InvalidInput("payload.mass_kg = " + format_number(payload.mass_kg) + " is more than " +
                       format_number(kMaxMassKg));
  }
  if (payload.p_ECm.cwiseAbs().maxCoeff() > kMaxLengthM) {
    throw InvalidInput("payload.com_m is more than " + format_number(kMaxLengthM) + " m from the tip");
  }
  if (payload.I_Cm_E.cwiseAbs().maxCoeff() > kMaxInertiaKgm2) {
    throw InvalidInput("payload.inertia_kgm2 has an entry beyond " + format_number(kMaxInertiaKgm2));
  }
  const double asymmetry = (payload.I_Cm_E - payload.I_Cm_E.transpose()).cwiseAbs().maxCoeff();
  if (asymmetry > 1e-12 * std::max(1e-300, payload.I_Cm_E.cwiseAbs().maxCoeff())) {
    throw InvalidInput("payload.inertia_kgm2 is not symmetric");
  }
  const Vec3 moments = Eigen::SelfAdjointEigenSolver<Mat3>(payload.I_Cm_E).eigenvalues();
  const double scale = std::max(1.0, payload.I_Cm_E.cwiseAbs().maxCoeff());
  if (moments.minCoeff() < -1e-12 * scale) {
    throw InvalidInput("payload.inertia_kgm2 is not positive semi-definite (principal moments " +
                       format_number(moments[0]) + ", " + format_number(moments[1]) + ", " +
                       format_number(moments[2]) + ")");
  }
  for (std::size_t i = 0; i < payload.points.size(); ++i) {
    if (!payload.points[i].p_EP.allFinite()) {
      throw InvalidInput("payload.points[" + std::to_string(i) + "] ('" +
                         payload.points[i].name + "') has a non-finite coordinate");
    }
    if (payload.points[i].p_EP.cwiseAbs().maxCoeff() > kMaxLengthM) {
      throw InvalidInput("payload.points[" + std::to_string(i) + "] ('" + payload.points[i].name +
                         "') is more than " + format_number(kMaxLengthM) + " m from the tip");
    }
  }
  std::vector<std::string> warnings;
  if (moments[0] + moments[1] < moments[2] - 1e-9 * scale) {
    warnings.push_back("payload.inertia_kgm2 violates the triangle inequality (principal "
                       "moments " + format_number(moments[0]) + ", " + format_number(moments[1]) +
                       ", " + format_number(moments[2]) + ")");
  }
  return warnings;
}

Mat6 payload_spatial_inertia(const Payload& payload, const Mat3& R_WE) {
  const double m = payload.mass_kg;
  const Vec3 c_W = R_WE * payload.p_ECm;
  const Mat3 H = hat(c_W);
  Mat6 C;
  C.topLeftCorner<3, 3>() = m * Mat3::Identity();
  C.topRightCorner<3, 3>() = -m * H;
  C.bottomLeftCorner<3, 3>() = m * H;
  C.bottomRightCorner<3, 3>() = R_WE * payload.I_Cm_E * R_WE.transpose() + m * H.transpose() * H;
  return C;
}

Mat6 exact_update(const Mat6& X, const Mat6& C) {
  const Mat6 A = Mat6::Identity() + X * C;
  Mat6 X_star = A.partialPivLu().solve(X);
  return 0.5 * (X_star + X_star.transpose());  // symmetric up to round-off
}

ExactPayloadUpdate::ExactPayloadUpdate(const Payload& payload) {
  validate_payload(payload);
  sqrt_mass_ = std::sqrt(payload.mass_kg);
  p_ECm_ = payload.p_ECm;
  // I = V diag(l) V^T = (V sqrt(l)) (V sqrt(l))^T; clamps round-off negatives of a PSD matrix.
  const Eigen::SelfAdjointEigenSolver<Mat3> eig(payload.I_Cm_E);
  L_E_ = eig.eigenvectors() * eig.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal();
  X_.setZero();
  GX_.setZero();
  S_chol_.setIdentity();
  scale_vv_ = 0.0;
}

void ExactPayloadUpdate::prepare(const Mat6& X, const Mat3& R_WE) {
  X_ = X;
  const double a = sqrt_mass_;
  const Mat3 H = hat(R_WE * p_ECm_);
  const Mat3 B = R_WE * L_E_;
  const Mat3 X_vv = X.topLeftCorner<3, 3>(), X_vw = X.topRightCorner<3, 3>();
  const Mat3 X_wv = X.bottomLeftCorner<3, 3>(), X_ww = X.bottomRightCorner<3, 3>();
  // G X = [[a (X_vv - H X_wv), a (X_vw - H X_ww)], [B^T X_wv, B^T X_ww]].
  const Mat3 P = X_vv - H * X_wv;
  const Mat3 Q = X_vw - H * X_ww;
  GX_.topLeftCorner<3, 3>() = a * P;
  GX_.topRightCorner<3, 3>() = a * Q;
  const Mat3 Bt_X_ww = B.transpose() * X_ww;
  GX_.bottomLeftCorner<3, 3>() = B.transpose() * X_wv;
  GX_.bottomRightCorner<3, 3>() = Bt_X_ww;
  // S = I + G X G^T with G^T = [[a I, 0], [a H, B]] (since -H^T = H).
  Mat6 S;
  S.topLeftCorner<3, 3>() = Mat3::Identity() + (a * a) * (P + Q * H);
  S.topRightCorner<3, 3>() = a * Q * B;
  S.bottomLeftCorner<3, 3>() = S.topRightCorner<3, 3>().transpose();
  S.bottomRightCorner<3, 3>() = Mat3::Identity() + Bt_X_ww * B;
  // Cholesky of S (SPD, eigenvalues >= 1): fixed-size loops, no pivoting needed.
  S_chol_.setZero();
  for (int j = 0; j < 6; ++j) {
    double d = S(j, j);
    for (int k = 0; k < j; ++k) d -= S_chol_(j, k) * S_chol_(j, k);
    const double inv_l_jj = 1.0 / std::sqrt(d);
    S_chol_(j, j) = inv_l_jj;  // the diagonal holds reciprocals (multiplications in solves)
    for (int i = j + 1; i < 6; ++i) {
      double v = S(i, j);
      for (int k = 0; k < j; ++k) v -= S_chol_(i, k) * S_chol_(j, k);
      S_chol_(i, j) = v * inv_l_jj;
    }
  }
  scale_vv_ = X_vv.cwiseAbs().maxCoeff();
}

ReflectedMass ExactPayloadUpdate::mass(const Vec3& u, const Vec3& r_W) const {
  // The point's translational row is w^T [v; w] with w = [u; r_W x u] (math.md section 1).
  Vec6 w;
  w << u, r_W.cross(u);
  const Vec6 Xw = X_ * w;
  Vec6 z = GX_ * w;  // then z <- L^-1 z
  for (int i = 0; i < 6; ++i) {
    double v = z[i];
    for (int k = 0; k < i; ++k) v -= S_chol_(i, k) * z[k];
    z[i] = v * S_chol_(i, i);
  }
  const double denominator = w.dot(Xw) - z.squaredNorm();
  if (!(scale_vv_ > 0.0) || denominator <= kUnreachableRelTol * scale_vv_) {
    return {std::numeric_limits<double>::infinity(), false};
  }
  return {1.0 / denominator, true};
}

Mat3 ExactPayloadUpdate::point_block(const Vec3& r_W) const {
  // Rows of the point's translational velocity: W^T [v; w] with W = [I; hat(r_W)], so
  // X*_PP = W^T X W - Z^T Z with Z = L^-1 G X W.
  const Mat3 R = hat(r_W);
  Eigen::Matrix<double, 6, 3> Z = GX_.leftCols<3>() + GX_.rightCols<3>() * R;
  for (int i = 0; i < 6; ++i) {
    for (int k = 0; k < i; ++k) Z.row(i) -= S_chol_(i, k) * Z.row(k);
    Z.row(i) *= S_chol_(i, i);
  }
  const Mat3 XW_v = X_.topLeftCorner<3, 3>() + X_.topRightCorner<3, 3>() * R;
  const Mat3 XW_w = X_.bottomLeftCorner<3, 3>() + X_.bottomRightCorner<3, 3>() * R;
  return XW_v + R.transpose() * XW_w - Z.transpose() * Z;
}

ReflectedMass ExactPayloadUpdate::mass_along(const Mat3& X_PP, const Vec3& u) const {
  const double denominator = u.dot(X_PP * u);
  if (!(scale_vv_ > 0.0) || denominator <= kUnreachableRelTol * scale_vv_) {
    return {std::numeric_limits<double>::infinity(), false};
  }
  return {1.0 / denominator, true};
}

Mat6 ExactPayloadUpdate::X_star() const {
  Mat6 L = S_chol_;  // restore the diagonal, then Z = L^-1 G X
  for (int i = 0; i < 6; ++i) L(i, i) = 1.0 / S_chol_(i, i);
  Mat6 Z = GX_;
  L.triangularView<Eigen::Lower>().solveInPlace(Z);
  return X_ - Z.transpose() * Z;
}

UpdateMethod parse_update_method(std::string_view name) {
  if (name == "exact") return UpdateMethod::kExact;
  if (name == "schur") return UpdateMethod::kSchur;
  if (name == "rotation_locked") return UpdateMethod::kRotationLocked;
  if (name == "point_mass") return UpdateMethod::kPointMass;
  if (name == "from_scratch") return UpdateMethod::kFromScratch;
  throw InvalidInput("method '" + std::string(name) +
                     "' is unknown; use exact, schur, rotation_locked, point_mass or "
                     "from_scratch");
}

std::string_view to_string(UpdateMethod method) {
  switch (method) {
    case UpdateMethod::kExact: return "exact";
    case UpdateMethod::kSchur: return "schur";
    case UpdateMethod::kRotationLocked: return "rotation_locked";
    case UpdateMethod::kPointMass: return "point_mass";
    case UpdateMethod::kFromScratch: return "from_scratch";
  }
  return "exact";
}

Mat3 schur_update_vv(const Mat6& X, int dof, const Payload& payload, const Mat3& R_WE) {
  require_invertible_X(X, dof, "schur");
  const Mat6 Lambda = lambda_of(X);
  const double m = payload.mass_kg;
  const Mat3 H = hat(R_WE * payload.p_ECm);
  const Mat3 I_W = R_WE * payload.I_Cm_E * R_WE.transpose();
  const Mat3 A = Lambda.topLeftCorner<3, 3>() + m * Mat3::Identity();
  const Mat3 B = Lambda.topRightCorner<3, 3>() - m * H;
  const Mat3 D = Lambda.bottomRightCorner<3, 3>() + I_W + m * H.transpose() * H;
  const Mat3 schur = A - B * D.llt().solve(B.transpose());
  return schur.llt().solve(Mat3::Identity());
}

Mat3 rotation_locked_update_vv(const Mat6& X, int dof, double mass_kg) {
  require_invertible_X(X, dof, "rotation_locked");
  const Mat3 A = lambda_of(X).topLeftCorner<3, 3>() + mass_kg * Mat3::Identity();
  return A.llt().solve(Mat3::Identity());
}

Mat3 point_mass_update_vv(const Mat6& X, double mass_kg) {
  const Mat3 X_vv = X.topLeftCorner<3, 3>();
  // (I + m X_vv) is invertible for any PSD X_vv; X_vv (I + m X_vv)^-1 is symmetric.
  const Mat3 result = (Mat3::Identity() + mass_kg * X_vv).transpose().partialPivLu()
                          .solve(X_vv.transpose()).transpose();
  return 0.5 * (result + result.transpose());
}

MethodMass payload_tip_mass(const Mat6& X, int dof, const Payload& payload, const Mat3& R_WE,
                            const Vec3& u, UpdateMethod method) {
  MethodMass out;
  out.method = method;
  const Mat6 X_star = exact_update(X, payload_spatial_inertia(payload, R_WE));
  out.exact_mass = reflected_mass(X_star, u);
  switch (method) {
    case UpdateMethod::kExact: out.method_mass = out.exact_mass; break;
    case UpdateMethod::kSchur:
      out.method_mass = mass_from_vv(schur_update_vv(X, dof, payload, R_WE), u);
      break;
    case UpdateMethod::kRotationLocked:
      out.method_mass = mass_from_vv(rotation_locked_update_vv(X, dof, payload.mass_kg), u);
      break;
    case UpdateMethod::kPointMass:
      out.method_mass = mass_from_vv(point_mass_update_vv(X, payload.mass_kg), u);
      break;
    case UpdateMethod::kFromScratch:
      throw InvalidInput("from_scratch is not a closed-form update; use attach_payload");
  }
  if (out.exact_mass.reachable && out.method_mass.reachable) {
    out.relative_error =
        (out.method_mass.mass_kg - out.exact_mass.mass_kg) / out.exact_mass.mass_kg;
  } else if (out.exact_mass.reachable != out.method_mass.reachable) {
    out.relative_error = std::numeric_limits<double>::infinity();
  }
  return out;
}

Model attach_payload(const Model& model, const Payload& payload) {
  validate_payload(payload);
  std::vector<Dof> dofs = model.dofs();
  const RigidInertia in_tip{payload.mass_kg, payload.p_ECm, payload.I_Cm_E};
  dofs.back().body = dofs.back().body + in_tip.transformed(model.X_last_tip());
  return Model(model.name() + "+payload", model.base_link(), model.tip_link(), std::move(dofs),
               model.X_last_tip(), model.warnings());
}

}  // namespace safetymap
