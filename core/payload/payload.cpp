#include "core/payload/payload.hpp"

#include <cmath>
#include <cstring>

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
  c_W_.setZero();
  B_.setZero();
  Q_.setZero();
  K_.setZero();
  S_L_.setIdentity();
  S_d_inv_.setOnes();
  scale_vv_ = 0.0;
}

// Every small fixed-length loop below is unrolled into straight-line code (GCC and Clang honour
// this pragma; at -O2 GCC keeps most of them as loops otherwise).
#define SM_UNROLL _Pragma("GCC unroll 8")

namespace {

// 3x3 kernels on column-major Eigen storage (Eigen's 3x3 products are calls at -O2).

// A x.
inline Vec3 apply3(const Mat3& A, const Vec3& x) {
  return {A(0, 0) * x[0] + A(0, 1) * x[1] + A(0, 2) * x[2],
          A(1, 0) * x[0] + A(1, 1) * x[1] + A(1, 2) * x[2],
          A(2, 0) * x[0] + A(2, 1) * x[1] + A(2, 2) * x[2]};
}

// A^T x.
inline Vec3 apply3_t(const Mat3& A, const Vec3& x) {
  return {A(0, 0) * x[0] + A(1, 0) * x[1] + A(2, 0) * x[2],
          A(0, 1) * x[0] + A(1, 1) * x[1] + A(2, 1) * x[2],
          A(0, 2) * x[0] + A(1, 2) * x[1] + A(2, 2) * x[2]};
}

// The 3x3 block of a 6x6 at (row r, column c) times x.
inline Vec3 apply_block(const Mat6& A, int r, int c, const Vec3& x) {
  return {A(r, c) * x[0] + A(r, c + 1) * x[1] + A(r, c + 2) * x[2],
          A(r + 1, c) * x[0] + A(r + 1, c + 1) * x[1] + A(r + 1, c + 2) * x[2],
          A(r + 2, c) * x[0] + A(r + 2, c + 1) * x[1] + A(r + 2, c + 2) * x[2]};
}

// Part of S = L D L^T for a symmetric positive definite 6x6 S (lower triangle read), left-
// looking: columns First..Last-1, rows RowBegin..RowEnd-1 below the diagonal (and the diagonal
// if Diagonal), with every entry they need already factored. Unit lower L (strictly lower part written), reciprocal diagonal d_inv,
// W(i, k) = L(i, k) D(k). Called on locals of the caller only (no aliasing).
template <int First, int Last, int RowBegin, int RowEnd, bool Diagonal>
inline void ldl6_part(const Mat6& S, Mat6& L, Mat6& W, Vec6& d_inv) {
  SM_UNROLL
  for (int j = First; j < Last; ++j) {
    if constexpr (Diagonal) {
      double d = S(j, j);
      SM_UNROLL
      for (int k = 0; k < j; ++k) d -= L(j, k) * W(j, k);
      d_inv[j] = 1.0 / d;
    }
    const double inv = d_inv[j];
    SM_UNROLL
    for (int i = std::max(j + 1, RowBegin); i < RowEnd; ++i) {
      double w = S(i, j);
      SM_UNROLL
      for (int k = 0; k < j; ++k) w -= L(i, k) * W(j, k);
      W(i, j) = w;
      L(i, j) = w * inv;
    }
  }
}

// z^T S^-1 z = |D^-1/2 L^-1 z|^2 for S = L D L^T.
inline double ldl6_form(const Mat6& L, const Vec6& d_inv, const double (&z)[6]) {
  double y[6];
  double sum = 0.0;
  SM_UNROLL
  for (int i = 0; i < 6; ++i) {
    double v = z[i];
    SM_UNROLL
    for (int k = 0; k < i; ++k) v -= L(i, k) * y[k];
    y[i] = v;
    sum += v * v * d_inv[i];
  }
  return sum;
}

}  // namespace

// S is ordered [w; v] here: rows 0-2 of G are B^T [0, I] and rows 3-5 a [I, -H]. S_ww depends
// only on B and X_ww, so its three columns are formed and factored first and their divisions
// overlap with forming the rest.
void ExactPayloadUpdate::prepare(const Mat6& X, const Mat3& R_WE) {
  // Locals throughout: the members could alias X and R_WE, which would force reloads.
  const double a = sqrt_mass_;
  const double m = a * a;
  Mat3 B, Q, K;
  SM_UNROLL
  for (int j = 0; j < 3; ++j) {
    const Vec3 b = apply3(R_WE, Vec3(L_E_(0, j), L_E_(1, j), L_E_(2, j)));
    B(0, j) = b[0];
    B(1, j) = b[1];
    B(2, j) = b[2];
  }
  // K = B^T X_ww; S_ww = I + K B.
  SM_UNROLL
  for (int j = 0; j < 3; ++j) {
    const Vec3 k = apply3_t(B, Vec3(X(3, j + 3), X(4, j + 3), X(5, j + 3)));
    K(0, j) = k[0];
    K(1, j) = k[1];
    K(2, j) = k[2];
  }
  Mat6 S, L, W;
  Vec6 d_inv;
  SM_UNROLL
  for (int j = 0; j < 3; ++j) {
    SM_UNROLL
    for (int i = j; i < 3; ++i) {
      S(i, j) = (i == j ? 1.0 : 0.0) + K(i, 0) * B(0, j) + K(i, 1) * B(1, j) + K(i, 2) * B(2, j);
    }
  }
  ldl6_part<0, 3, 0, 3, true>(S, L, W, d_inv);  // the w block alone
  // Q = X_vw - H X_ww column by column ((H x) = c x x); S_vw = a Q B (row block v, columns w).
  const Vec3 c = apply3(R_WE, p_ECm_);
  SM_UNROLL
  for (int j = 0; j < 3; ++j) {
    const Vec3 q = Vec3(X(0, j + 3), X(1, j + 3), X(2, j + 3)) -
                   c.cross(Vec3(X(3, j + 3), X(4, j + 3), X(5, j + 3)));
    Q(0, j) = q[0];
    Q(1, j) = q[1];
    Q(2, j) = q[2];
  }
  SM_UNROLL
  for (int j = 0; j < 3; ++j) {
    const Vec3 b_j(B(0, j), B(1, j), B(2, j));
    const Vec3 s = a * apply3(Q, b_j);  // column j of S_vw
    S(3, j) = s[0];
    S(4, j) = s[1];
    S(5, j) = s[2];
  }
  // S_vv = I + m (P + Q H), P = X_vv - H X_wv: X at the centre of mass (translation, symmetric).
  // Lower triangle: P(i, j) = X(i, j) - (c x X_wv e_j)_i, (Q H)(i, j) = (q_i x c)_j.
  SM_UNROLL
  for (int j = 0; j < 3; ++j) {
    const int j1 = (j + 1) % 3, j2 = (j + 2) % 3;
    SM_UNROLL
    for (int i = j; i < 3; ++i) {
      const int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
      const double p = X(i, j) - (c[i1] * X(3 + i2, j) - c[i2] * X(3 + i1, j));
      const double qh = Q(i, j1) * c[j2] - Q(i, j2) * c[j1];
      S(3 + i, 3 + j) = (i == j ? 1.0 : 0.0) + m * (p + qh);
    }
  }
  ldl6_part<0, 3, 3, 6, false>(S, L, W, d_inv);  // rows v of columns w
  ldl6_part<3, 6, 0, 6, true>(S, L, W, d_inv);
  // X_vv is PSD, so its largest entry is on the diagonal.
  const double scale_vv = std::max(std::max(std::abs(X(0, 0)), std::abs(X(1, 1))), std::abs(X(2, 2)));

  std::memcpy(X_.data(), X.data(), sizeof(Mat6));  // Eigen's 6x6 assignment is a call at -O2
  c_W_ = c;
  B_ = B;
  Q_ = Q;
  K_ = K;
  SM_UNROLL
  for (int j = 0; j < 5; ++j) {
    SM_UNROLL
    for (int i = j + 1; i < 6; ++i) S_L_(i, j) = L(i, j);
  }
  S_d_inv_ = d_inv;
  scale_vv_ = scale_vv;
}

ReflectedMass ExactPayloadUpdate::mass(const Vec3& u, const Vec3& r_W) const {
  // The point's translational row is w^T [v; w] with w = [u; rho], rho = r_W x u (math.md
  // section 1); z = G X w = [B^T (X w)_w; a ((X w)_v - c x (X w)_w)] (order [w; v]).
  const Vec3 xw_w0 = apply_block(X_, 3, 0, u);
  const Vec3 xw_v = apply_block(X_, 0, 0, u);
  double wXw = u.dot(xw_v);
  Vec3 z_w = apply3_t(B_, xw_w0);
  Vec3 z_v = xw_v - c_W_.cross(xw_w0);
  if (!r_W.isZero(0.0)) {
    // With rho: (X w)_v += X_vw rho, (X w)_w += X_ww rho; z_v += Q rho, z_w += K rho.
    const Vec3 rho = r_W.cross(u);
    wXw += 2.0 * rho.dot(xw_w0) + rho.dot(apply_block(X_, 3, 3, rho));  // u^T X_vw rho = rho^T X_wv u
    z_w += apply3(K_, rho);
    z_v += apply3(Q_, rho);
  }
  const double a = sqrt_mass_;
  const double z[6] = {z_w[0], z_w[1], z_w[2], a * z_v[0], a * z_v[1], a * z_v[2]};
  const double denominator = wXw - ldl6_form(S_L_, S_d_inv_, z);
  if (!(scale_vv_ > 0.0) || denominator <= kUnreachableRelTol * scale_vv_) {
    return {std::numeric_limits<double>::infinity(), false};
  }
  return {1.0 / denominator, true};
}

Mat3 ExactPayloadUpdate::point_block(const Vec3& r_W) const {
  // Rows of the point's translational velocity: W^T [v; w] with W = [I; hat(r_W)], so
  // X*_PP = W^T X W - Z^T S^-1 Z with Z = G X W (6 x 3), column k from w = W e_k.
  const Mat3 R = hat(r_W);
  const bool at_tip = r_W.isZero(0.0);
  Eigen::Matrix<double, 6, 3> Y;  // Z (rows w, v), then L^-1 Z
  Mat3 XW;                        // W^T X W
  SM_UNROLL
  for (int k = 0; k < 3; ++k) {
    Vec3 xw_v(X_(0, k), X_(1, k), X_(2, k)), xw_w(X_(3, k), X_(4, k), X_(5, k));
    Vec3 z_w = apply3_t(B_, xw_w);
    Vec3 z_v = xw_v - c_W_.cross(xw_w);
    if (!at_tip) {
      const Vec3 rho(R(0, k), R(1, k), R(2, k));
      xw_v += apply_block(X_, 0, 3, rho);
      xw_w += apply_block(X_, 3, 3, rho);
      z_w += apply3(K_, rho);
      z_v += apply3(Q_, rho);
      xw_v += apply3_t(R, xw_w);  // W^T X w = (X w)_v + R^T (X w)_w
    }
    SM_UNROLL
    for (int i = 0; i < 3; ++i) {
      XW(i, k) = xw_v[i];
      Y(i, k) = z_w[i];
      Y(3 + i, k) = sqrt_mass_ * z_v[i];
    }
  }
  SM_UNROLL
  for (int i = 1; i < 6; ++i) {
    SM_UNROLL
    for (int k = 0; k < i; ++k) {
      Y(i, 0) -= S_L_(i, k) * Y(k, 0);
      Y(i, 1) -= S_L_(i, k) * Y(k, 1);
      Y(i, 2) -= S_L_(i, k) * Y(k, 2);
    }
  }
  // X*_PP = W^T X W - Y^T D^-1 Y (symmetric).
  Mat3 X_PP;
  SM_UNROLL
  for (int j = 0; j < 3; ++j) {
    SM_UNROLL
    for (int i = 0; i <= j; ++i) {
      double correction = 0.0;
      SM_UNROLL
      for (int k = 0; k < 6; ++k) correction += Y(k, i) * S_d_inv_[k] * Y(k, j);
      X_PP(i, j) = 0.5 * (XW(i, j) + XW(j, i)) - correction;
      X_PP(j, i) = X_PP(i, j);
    }
  }
  return X_PP;
}

Mat6 ExactPayloadUpdate::X_star() const {
  // G X (rows w, v) = [[B^T X_wv, K], [a (X_vv - H X_wv), a Q]]; Y = L^-1 G X.
  Mat6 Y;
  Y.topLeftCorner<3, 3>() = B_.transpose() * X_.bottomLeftCorner<3, 3>();
  Y.topRightCorner<3, 3>() = K_;
  Y.bottomLeftCorner<3, 3>() =
      sqrt_mass_ * (X_.topLeftCorner<3, 3>() - hat(c_W_) * X_.bottomLeftCorner<3, 3>());
  Y.bottomRightCorner<3, 3>() = sqrt_mass_ * Q_;
  S_L_.triangularView<Eigen::UnitLower>().solveInPlace(Y);
  const Mat6 X_star = X_ - Y.transpose() * S_d_inv_.asDiagonal() * Y;
  return 0.5 * (X_star + X_star.transpose());
}

#undef SM_UNROLL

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
