#include "core/payload/payload.hpp"

#include <cmath>
#include <cstring>
#include <type_traits>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "core/common/error.hpp"
#include "core/common/simd.hpp"

namespace safetymap {
namespace {

void require_invertible_K_pseudo(const Mat6& K_pseudo, int dof, const char* method) {
  if (dof < 6) {
    throw NotApplicable(std::string(method) +
                        " needs Lambda = K_pseudo^-1, which does not exist for a "
                        "robot with " +
                        std::to_string(dof) + " joints (n < 6); use exact");
  }
  const Eigen::SelfAdjointEigenSolver<Mat6> eig(K_pseudo, Eigen::EigenvaluesOnly);
  const double largest = eig.eigenvalues().maxCoeff();
  if (!(largest > 0.0) || eig.eigenvalues().minCoeff() <= 1e-12 * largest) {
    throw NotApplicable(
        std::string(method) +
        " needs Lambda = K_pseudo^-1, but K_pseudo is singular at this configuration "
        "(condition number above 1e12); use exact");
  }
}

Mat6 lambda_of(const Mat6& K_pseudo) {
  return K_pseudo.llt().solve(Mat6::Identity());
}

ReflectedMass mass_from_vv(const Mat3& K_pseudo_vv, const Vec3& u) {
  Mat6 K_pseudo = Mat6::Zero();
  K_pseudo.topLeftCorner<3, 3>() = K_pseudo_vv;
  return reflected_mass(K_pseudo, u);
}

}  // namespace

Mat3 inertia_from_components(double ixx, double iyy, double izz, double ixy, double ixz,
                             double iyz) {
  Mat3 I;
  I << ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz;
  return I;
}

void validate_point(const PointOfInterest& point, std::string_view field) {
  const std::string label = std::string(field) + " ('" + point.name.substr(0, 64) + "')";
  if (!point.p_EP.allFinite()) throw InvalidInput(label + " has a non-finite coordinate");
  if (point.p_EP.cwiseAbs().maxCoeff() > kMaxLengthM) {
    throw InvalidInput(label + " is more than " + format_number(kMaxLengthM) + " m from the tip");
  }
  if (point.contact) validate_contact(*point.contact, std::string(field) + ".contact");
}

ValidatedPayload::ValidatedPayload(Payload unchecked)
    : payload(std::move(unchecked)), warnings(validate_payload(payload)) {}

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
    throw InvalidInput("payload.com_m is more than " + format_number(kMaxLengthM) +
                       " m from the tip");
  }
  if (payload.I_Cm_E.cwiseAbs().maxCoeff() > kMaxInertiaKgm2) {
    throw InvalidInput("payload.inertia_kgm2 has an entry beyond " +
                       format_number(kMaxInertiaKgm2));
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
    validate_point(payload.points[i], "payload.points[" + std::to_string(i) + "]");
  }
  if (payload.shape) {
    validate_payload_shape(*payload.shape);
    for (std::size_t i = 0; i < payload.points.size(); ++i) {
      if (payload.points[i].name == kLeadingPointName) {
        throw InvalidInput("payload.points[" + std::to_string(i) + "].name = '" +
                           std::string(kLeadingPointName) +
                           "' is the name of the shape's leading point; choose another name");
      }
    }
  }
  if (payload.leading_contact) {
    if (!payload.shape) {
      throw InvalidInput(
          "payload.leading_contact is given without payload.shape; the leading "
          "point is a point of the shape");
    }
    validate_contact(*payload.leading_contact, "payload.leading_contact");
  }
  std::vector<std::string> warnings;
  if (moments[0] + moments[1] < moments[2] - 1e-9 * scale) {
    warnings.push_back(
        "payload.inertia_kgm2 violates the triangle inequality (principal "
        "moments " +
        format_number(moments[0]) + ", " + format_number(moments[1]) + ", " +
        format_number(moments[2]) + ")");
  }
  if (payload.shape) {
    warnings.push_back(
        "payload.shape: its leading point, the point of the shape farthest along the motion "
        "direction, is evaluated per configuration and direction as point '" +
        std::string(kLeadingPointName) +
        "'; where a face or an edge leads, the centre of that face or edge is taken");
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

Mat6 exact_update(const Mat6& K_pseudo, const Mat6& C) {
  const Mat6 A = Mat6::Identity() + K_pseudo * C;
  Mat6 K_pseudo_star = A.partialPivLu().solve(K_pseudo);
  return 0.5 * (K_pseudo_star + K_pseudo_star.transpose());  // symmetric up to round-off
}

namespace {

detail::FactoredPayload factored_valid_payload(const Payload& payload) {
  detail::FactoredPayload out;
  out.sqrt_mass = std::sqrt(payload.mass_kg);
  out.p_ECm = payload.p_ECm;
  // I = V diag(l) V^T = (V sqrt(l)) (V sqrt(l))^T; clamps round-off negatives of a PSD matrix.
  const Eigen::SelfAdjointEigenSolver<Mat3> eig(payload.I_Cm_E);
  out.L_E = eig.eigenvectors() * eig.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal();
  return out;
}

detail::FactoredPayload factored_payload(const Payload& payload) {
  validate_payload(payload);
  return factored_valid_payload(payload);
}

template <int L>
void clear(detail::FactoredState<L>& state) {
  std::memset(&state, 0, sizeof(state));
  for (int i = 0; i < 6; ++i) {
    for (int l = 0; l < L; ++l) state.S_d_inv[i][l] = 1.0;
  }
}

}  // namespace

ExactPayloadUpdate::ExactPayloadUpdate(const Payload& payload)
    : payload_(factored_payload(payload)) {
  clear(state_);
}

ExactPayloadUpdatePair::ExactPayloadUpdatePair(const Payload& payload)
    : payload_(factored_payload(payload)) {
  clear(state_);
}

ExactPayloadUpdatePair::ExactPayloadUpdatePair(const ValidatedPayload& payload)
    : payload_(factored_valid_payload(payload.payload)) {
  clear(state_);
}

namespace {

// The kernels below run on one configuration (L = 1, T = double) or two at once (L = 2,
// T = DoublePair, core/common/simd.hpp). Every small fixed-length loop is unrolled (SM_UNROLL).
// Every operation is lane-wise and in the same order for both, so each lane's result is
// bit-identical to the single path. Locals throughout: state members could alias the inputs,
// forcing reloads.

template <int L>
using Lane = std::conditional_t<L == 1, double, DoublePair>;

template <int L>
inline Lane<L> get(const double (&v)[L]) {
  if constexpr (L == 1) {
    return v[0];
  } else {
    return load_pair(v);
  }
}

template <int L>
inline void put(double (&v)[L], const Lane<L>& t) {
  if constexpr (L == 1) {
    v[0] = t;
  } else {
    store_pair(v, t);
  }
}

// Entry (i, j) of the matrices of the L lanes (m1 unused when L = 1) as one value. The lanes'
// matrices come as pointers passed by value (kept in registers, not reloaded from memory).
template <int L, class M>
inline Lane<L> gather(const M* m0, const M* m1, int i, int j) {
  if constexpr (L == 1) {
    (void)m1;
    return (*m0)(i, j);
  } else {
    return DoublePair{(*m0)(i, j), (*m1)(i, j)};
  }
}

template <int L>
inline Lane<L> gather(const Vec3* r, int i) {
  if constexpr (L == 1) {
    return r[0][i];
  } else {
    return DoublePair{r[0][i], r[1][i]};
  }
}

template <int L>
inline Lane<L> zero() {
  if constexpr (L == 1) {
    return 0.0;
  } else {
    return DoublePair{0.0, 0.0};
  }
}

// Part of S = L D L^T (left-looking, lower triangle of S read): columns First..Last-1, rows
// RowBegin..RowEnd-1 below the diagonal (and the diagonal if Diagonal), with every entry they
// need already factored. W(i, k) = L(i, k) D(k).
template <int First, int Last, int RowBegin, int RowEnd, bool Diagonal, class T>
inline void ldl6_part(const T (&S)[6][6], T (&Lf)[6][6], T (&W)[6][6], T (&d_inv)[6]) {
  SM_UNROLL
  for (int j = First; j < Last; ++j) {
    if constexpr (Diagonal) {
      T d = S[j][j];
      SM_UNROLL
      for (int k = 0; k < j; ++k) d -= Lf[j][k] * W[j][k];
      d_inv[j] = 1.0 / d;
    }
    SM_UNROLL
    for (int i = std::max(j + 1, RowBegin); i < RowEnd; ++i) {
      T w = S[i][j];
      SM_UNROLL
      for (int k = 0; k < j; ++k) w -= Lf[i][k] * W[j][k];
      W[i][j] = w;
      Lf[i][j] = w * d_inv[j];
    }
  }
}

// S is ordered [w; v]: rows 0-2 of G are [0, B^T] and rows 3-5 a [I, -H]. S_ww depends only on
// B and K_pseudo_ww, so its three columns are formed and factored first and their divisions overlap
// with forming the rest.
template <int L>
void prepare_kernel(const detail::FactoredPayload& pl, const Mat6* K_pseudo0, const Mat3* R0,
                    const Mat6* K_pseudo1, const Mat3* R1, detail::FactoredState<L>& st) {
  using T = Lane<L>;
  const double a = pl.sqrt_mass;
  const double m = a * a;
  T B[3][3], BtKww[3][3], Q[3][3], c[3];
  SM_UNROLL
  for (int i = 0; i < 3; ++i) {
    const T r0 = gather<L>(R0, R1, i, 0), r1 = gather<L>(R0, R1, i, 1),
            r2 = gather<L>(R0, R1, i, 2);
    SM_UNROLL
    for (int j = 0; j < 3; ++j) B[i][j] = r0 * pl.L_E(0, j) + r1 * pl.L_E(1, j) + r2 * pl.L_E(2, j);
    c[i] = r0 * pl.p_ECm[0] + r1 * pl.p_ECm[1] + r2 * pl.p_ECm[2];
  }
  T K_pseudo_ww[3][3];
  SM_UNROLL
  for (int i = 0; i < 3; ++i) {
    SM_UNROLL
    for (int j = 0; j < 3; ++j) K_pseudo_ww[i][j] = gather<L>(K_pseudo0, K_pseudo1, 3 + i, 3 + j);
  }
  // BtKww = B^T K_pseudo_ww; S_ww = I + BtKww B (lower triangle).
  SM_UNROLL
  for (int i = 0; i < 3; ++i) {
    SM_UNROLL
    for (int j = 0; j < 3; ++j) {
      BtKww[i][j] =
          B[0][i] * K_pseudo_ww[0][j] + B[1][i] * K_pseudo_ww[1][j] + B[2][i] * K_pseudo_ww[2][j];
    }
  }
  T S[6][6], Lf[6][6], W[6][6], d_inv[6];
  SM_UNROLL
  for (int j = 0; j < 3; ++j) {
    SM_UNROLL
    for (int i = j; i < 3; ++i) {
      S[i][j] = (i == j ? 1.0 : 0.0) + BtKww[i][0] * B[0][j] + BtKww[i][1] * B[1][j] +
                BtKww[i][2] * B[2][j];
    }
  }
  ldl6_part<0, 3, 0, 3, true>(S, Lf, W, d_inv);  // the w block alone
  // Q = K_pseudo_vw - H K_pseudo_ww column by column ((H x) = c x x); S_vw = a Q B (rows v, columns
  // w).
  SM_UNROLL
  for (int j = 0; j < 3; ++j) {
    SM_UNROLL
    for (int i = 0; i < 3; ++i) {
      const int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
      Q[i][j] = gather<L>(K_pseudo0, K_pseudo1, i, 3 + j) -
                (c[i1] * K_pseudo_ww[i2][j] - c[i2] * K_pseudo_ww[i1][j]);
    }
  }
  SM_UNROLL
  for (int j = 0; j < 3; ++j) {
    SM_UNROLL
    for (int i = 0; i < 3; ++i) {
      S[3 + i][j] = a * (Q[i][0] * B[0][j] + Q[i][1] * B[1][j] + Q[i][2] * B[2][j]);
    }
  }
  // S_vv = I + m (P + Q H), P = K_pseudo_vv - H K_pseudo_wv: K_pseudo at the centre of mass
  // (translation, symmetric). Lower triangle: P(i, j) = K_pseudo(i, j) - (c x K_pseudo_wv e_j)_i,
  // (Q H)(i, j) = (q_i x c)_j.
  SM_UNROLL
  for (int j = 0; j < 3; ++j) {
    const int j1 = (j + 1) % 3, j2 = (j + 2) % 3;
    SM_UNROLL
    for (int i = j; i < 3; ++i) {
      const int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
      const T p = gather<L>(K_pseudo0, K_pseudo1, i, j) -
                  (c[i1] * gather<L>(K_pseudo0, K_pseudo1, 3 + i2, j) -
                   c[i2] * gather<L>(K_pseudo0, K_pseudo1, 3 + i1, j));
      const T qh = Q[i][j1] * c[j2] - Q[i][j2] * c[j1];
      S[3 + i][3 + j] = (i == j ? 1.0 : 0.0) + m * (p + qh);
    }
  }
  ldl6_part<0, 3, 3, 6, false>(S, Lf, W, d_inv);  // rows v of columns w
  ldl6_part<3, 6, 0, 6, true>(S, Lf, W, d_inv);

  SM_UNROLL
  for (int i = 0; i < 6; ++i) {
    SM_UNROLL
    for (int j = 0; j < 6; ++j) put<L>(st.K_pseudo[i][j], gather<L>(K_pseudo0, K_pseudo1, i, j));
  }
  SM_UNROLL
  for (int i = 0; i < 3; ++i) {
    put<L>(st.c[i], c[i]);
    SM_UNROLL
    for (int j = 0; j < 3; ++j) {
      put<L>(st.B[i][j], B[i][j]);
      put<L>(st.Q[i][j], Q[i][j]);
      put<L>(st.BtKww[i][j], BtKww[i][j]);
    }
  }
  SM_UNROLL
  for (int i = 1; i < 6; ++i) {
    SM_UNROLL
    for (int k = 0; k < i; ++k) put<L>(st.S_L[i][k], Lf[i][k]);
  }
  SM_UNROLL
  for (int i = 0; i < 6; ++i) put<L>(st.S_d_inv[i], d_inv[i]);
  // K_pseudo_vv is PSD, so its largest entry is on the diagonal.
  for (int l = 0; l < L; ++l) {
    const Mat6& K_pseudo_l = l == 0 ? *K_pseudo0 : *K_pseudo1;
    st.scale_vv[l] = std::max(std::max(std::abs(K_pseudo_l(0, 0)), std::abs(K_pseudo_l(1, 1))),
                              std::abs(K_pseudo_l(2, 2)));
  }
}

// The denominator u^T K_pseudo*_PP u of the reflected mass at the point offsets r (nullptr: the
// tip). The point's translational row is w^T [v; w] with w = [u; rho], rho = r x u (docs/physics.md
// section 1); z = G K_pseudo w = [B^T (K_pseudo w)_w; a ((K_pseudo w)_v - c x (K_pseudo w)_w)]
// (order [w; v]); u^T K_pseudo* u = w^T K_pseudo w - z^T S^-1 z with z^T S^-1 z = |D^-1/2 L^-1
// z|^2.
template <int L>
Lane<L> mass_kernel(const detail::FactoredPayload& pl, const detail::FactoredState<L>& st,
                    const Vec3& u, const Vec3* r) {
  using T = Lane<L>;
  T xv[3], xw[3];
  SM_UNROLL
  for (int i = 0; i < 3; ++i) {
    xv[i] = get<L>(st.K_pseudo[i][0]) * u[0] + get<L>(st.K_pseudo[i][1]) * u[1] +
            get<L>(st.K_pseudo[i][2]) * u[2];
    xw[i] = get<L>(st.K_pseudo[3 + i][0]) * u[0] + get<L>(st.K_pseudo[3 + i][1]) * u[1] +
            get<L>(st.K_pseudo[3 + i][2]) * u[2];
  }
  T wKw = u[0] * xv[0] + u[1] * xv[1] + u[2] * xv[2];
  T z[6];
  SM_UNROLL
  for (int i = 0; i < 3; ++i) {
    const int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
    z[i] = get<L>(st.B[0][i]) * xw[0] + get<L>(st.B[1][i]) * xw[1] + get<L>(st.B[2][i]) * xw[2];
    z[3 + i] = xv[i] - (get<L>(st.c[i1]) * xw[i2] - get<L>(st.c[i2]) * xw[i1]);
  }
  if (r != nullptr) {
    // With rho: (K_pseudo w)_v += K_pseudo_vw rho, (K_pseudo w)_w += K_pseudo_ww rho; z_v += Q rho,
    // z_w += BtKww rho.
    T rho[3];
    SM_UNROLL
    for (int i = 0; i < 3; ++i) {
      const int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
      rho[i] = gather<L>(r, i1) * u[i2] - gather<L>(r, i2) * u[i1];
    }
    T x_ww_rho[3];
    SM_UNROLL
    for (int i = 0; i < 3; ++i) {
      x_ww_rho[i] = get<L>(st.K_pseudo[3 + i][3]) * rho[0] +
                    get<L>(st.K_pseudo[3 + i][4]) * rho[1] + get<L>(st.K_pseudo[3 + i][5]) * rho[2];
      z[i] += get<L>(st.BtKww[i][0]) * rho[0] + get<L>(st.BtKww[i][1]) * rho[1] +
              get<L>(st.BtKww[i][2]) * rho[2];
      z[3 + i] +=
          get<L>(st.Q[i][0]) * rho[0] + get<L>(st.Q[i][1]) * rho[1] + get<L>(st.Q[i][2]) * rho[2];
    }
    // u^T K_pseudo_vw rho = rho^T K_pseudo_wv u.
    wKw += 2.0 * (rho[0] * xw[0] + rho[1] * xw[1] + rho[2] * xw[2]) +
           (rho[0] * x_ww_rho[0] + rho[1] * x_ww_rho[1] + rho[2] * x_ww_rho[2]);
  }
  SM_UNROLL
  for (int i = 3; i < 6; ++i) z[i] *= pl.sqrt_mass;
  T y[6];
  T sum = zero<L>();
  SM_UNROLL
  for (int i = 0; i < 6; ++i) {
    T v = z[i];
    SM_UNROLL
    for (int k = 0; k < i; ++k) v -= get<L>(st.S_L[i][k]) * y[k];
    y[i] = v;
    sum += v * v * get<L>(st.S_d_inv[i]);
  }
  return wKw - sum;
}

// K_pseudo*_PP at the offsets r (nullptr: the tip). Rows of the point's translational velocity:
// W^T [v; w] with W = [I; hat(r)], so K_pseudo*_PP = W^T K_pseudo W - Z^T S^-1 Z with Z = G
// K_pseudo W (6 x 3), column k from w = W e_k.
template <int L>
void point_block_kernel(const detail::FactoredPayload& pl, const detail::FactoredState<L>& st,
                        const Vec3* r, Lane<L> (&K_pseudo_PP)[3][3]) {
  using T = Lane<L>;
  T Y[6][3];    // Z (rows w, v), then L^-1 Z
  T WKW[3][3];  // W^T K_pseudo W
  SM_UNROLL
  for (int k = 0; k < 3; ++k) {
    T xv[3], xw[3];
    SM_UNROLL
    for (int i = 0; i < 3; ++i) {
      xv[i] = get<L>(st.K_pseudo[i][k]);
      xw[i] = get<L>(st.K_pseudo[3 + i][k]);
    }
    T z_w[3], z_v[3];
    SM_UNROLL
    for (int i = 0; i < 3; ++i) {
      const int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
      z_w[i] = get<L>(st.B[0][i]) * xw[0] + get<L>(st.B[1][i]) * xw[1] + get<L>(st.B[2][i]) * xw[2];
      z_v[i] = xv[i] - (get<L>(st.c[i1]) * xw[i2] - get<L>(st.c[i2]) * xw[i1]);
    }
    if (r != nullptr) {
      // rho = hat(r) e_k: column k of hat(r).
      T rho[3];
      SM_UNROLL
      for (int i = 0; i < 3; ++i) {
        const int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
        rho[i] = i1 == k ? -gather<L>(r, i2) : (i2 == k ? gather<L>(r, i1) : zero<L>());  // r x e_k
      }
      T dxv[3], dxw[3];
      SM_UNROLL
      for (int i = 0; i < 3; ++i) {
        dxv[i] = get<L>(st.K_pseudo[i][3]) * rho[0] + get<L>(st.K_pseudo[i][4]) * rho[1] +
                 get<L>(st.K_pseudo[i][5]) * rho[2];
        dxw[i] = get<L>(st.K_pseudo[3 + i][3]) * rho[0] + get<L>(st.K_pseudo[3 + i][4]) * rho[1] +
                 get<L>(st.K_pseudo[3 + i][5]) * rho[2];
        z_w[i] += get<L>(st.BtKww[i][0]) * rho[0] + get<L>(st.BtKww[i][1]) * rho[1] +
                  get<L>(st.BtKww[i][2]) * rho[2];
        z_v[i] +=
            get<L>(st.Q[i][0]) * rho[0] + get<L>(st.Q[i][1]) * rho[1] + get<L>(st.Q[i][2]) * rho[2];
      }
      SM_UNROLL
      for (int i = 0; i < 3; ++i) {
        xv[i] += dxv[i];
        xw[i] += dxw[i];
      }
      // W^T K_pseudo w = (K_pseudo w)_v + hat(r)^T (K_pseudo w)_w = (K_pseudo w)_v - r x (K_pseudo
      // w)_w.
      SM_UNROLL
      for (int i = 0; i < 3; ++i) {
        const int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
        xv[i] -= gather<L>(r, i1) * xw[i2] - gather<L>(r, i2) * xw[i1];
      }
    }
    SM_UNROLL
    for (int i = 0; i < 3; ++i) {
      WKW[i][k] = xv[i];
      Y[i][k] = z_w[i];
      Y[3 + i][k] = pl.sqrt_mass * z_v[i];
    }
  }
  SM_UNROLL
  for (int i = 1; i < 6; ++i) {
    SM_UNROLL
    for (int k = 0; k < i; ++k) {
      const T l_ik = get<L>(st.S_L[i][k]);
      Y[i][0] -= l_ik * Y[k][0];
      Y[i][1] -= l_ik * Y[k][1];
      Y[i][2] -= l_ik * Y[k][2];
    }
  }
  // K_pseudo*_PP = W^T K_pseudo W - Y^T D^-1 Y (symmetric).
  SM_UNROLL
  for (int j = 0; j < 3; ++j) {
    SM_UNROLL
    for (int i = 0; i <= j; ++i) {
      T correction = Y[0][i] * get<L>(st.S_d_inv[0]) * Y[0][j];
      SM_UNROLL
      for (int k = 1; k < 6; ++k) correction += Y[k][i] * get<L>(st.S_d_inv[k]) * Y[k][j];
      K_pseudo_PP[i][j] = 0.5 * (WKW[i][j] + WKW[j][i]) - correction;
      K_pseudo_PP[j][i] = K_pseudo_PP[i][j];
    }
  }
}

ReflectedMass from_denominator(double denominator, double scale_vv) {
  if (!(scale_vv > 0.0) || denominator <= kUnreachableRelTol * scale_vv) {
    return {std::numeric_limits<double>::infinity(), false};
  }
  return {1.0 / denominator, true};
}

}  // namespace

void ExactPayloadUpdate::prepare(const Mat6& K_pseudo, const Mat3& R_WE) {
  prepare_kernel<1>(payload_, &K_pseudo, &R_WE, nullptr, nullptr, state_);
}

ReflectedMass ExactPayloadUpdate::mass(const Vec3& u, const Vec3& r_W) const {
  const double denominator = mass_kernel<1>(payload_, state_, u, r_W.isZero(0.0) ? nullptr : &r_W);
  return from_denominator(denominator, state_.scale_vv[0]);
}

Mat3 ExactPayloadUpdate::point_block(const Vec3& r_W) const {
  double block[3][3];
  point_block_kernel<1>(payload_, state_, r_W.isZero(0.0) ? nullptr : &r_W, block);
  Mat3 K_pseudo_PP;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) K_pseudo_PP(i, j) = block[i][j];
  }
  return K_pseudo_PP;
}

Mat6 ExactPayloadUpdate::K_pseudo_star() const {
  // G K_pseudo (rows w, v) = [[B^T K_pseudo_wv, BtKww], [a (K_pseudo_vv - H K_pseudo_wv), a Q]]; Y
  // = L^-1 G K_pseudo.
  Mat6 K_pseudo, L = Mat6::Identity();
  Mat3 B, Q, BtKww;
  Vec3 c;
  Vec6 d_inv;
  for (int i = 0; i < 6; ++i) {
    for (int j = 0; j < 6; ++j) K_pseudo(i, j) = state_.K_pseudo[i][j][0];
    for (int k = 0; k < i; ++k) L(i, k) = state_.S_L[i][k][0];
    d_inv[i] = state_.S_d_inv[i][0];
  }
  for (int i = 0; i < 3; ++i) {
    c[i] = state_.c[i][0];
    for (int j = 0; j < 3; ++j) {
      B(i, j) = state_.B[i][j][0];
      Q(i, j) = state_.Q[i][j][0];
      BtKww(i, j) = state_.BtKww[i][j][0];
    }
  }
  const double a = payload_.sqrt_mass;
  Mat6 Y;
  Y.topLeftCorner<3, 3>() = B.transpose() * K_pseudo.bottomLeftCorner<3, 3>();
  Y.topRightCorner<3, 3>() = BtKww;
  Y.bottomLeftCorner<3, 3>() =
      a * (K_pseudo.topLeftCorner<3, 3>() - hat(c) * K_pseudo.bottomLeftCorner<3, 3>());
  Y.bottomRightCorner<3, 3>() = a * Q;
  L.triangularView<Eigen::UnitLower>().solveInPlace(Y);
  const Mat6 K_pseudo_star = K_pseudo - Y.transpose() * d_inv.asDiagonal() * Y;
  return 0.5 * (K_pseudo_star + K_pseudo_star.transpose());
}

void ExactPayloadUpdatePair::prepare(const Mat6& K_pseudo0, const Mat3& R_WE0,
                                     const Mat6& K_pseudo1, const Mat3& R_WE1) {
  prepare_kernel<2>(payload_, &K_pseudo0, &R_WE0, &K_pseudo1, &R_WE1, state_);
}

std::array<ReflectedMass, 2> ExactPayloadUpdatePair::mass(const Vec3& u, const Vec3& r_W0,
                                                          const Vec3& r_W1) const {
  const Vec3 r[2] = {r_W0, r_W1};
  const bool at_tip = r_W0.isZero(0.0) && r_W1.isZero(0.0);
  const DoublePair denominator = mass_kernel<2>(payload_, state_, u, at_tip ? nullptr : r);
  return {from_denominator(denominator[0], state_.scale_vv[0]),
          from_denominator(denominator[1], state_.scale_vv[1])};
}

std::array<Mat3, 2> ExactPayloadUpdatePair::point_block(const Vec3& r_W0, const Vec3& r_W1) const {
  const Vec3 r[2] = {r_W0, r_W1};
  const bool at_tip = r_W0.isZero(0.0) && r_W1.isZero(0.0);
  DoublePair block[3][3];
  point_block_kernel<2>(payload_, state_, at_tip ? nullptr : r, block);
  std::array<Mat3, 2> K_pseudo_PP;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      K_pseudo_PP[0](i, j) = block[i][j][0];
      K_pseudo_PP[1](i, j) = block[i][j][1];
    }
  }
  return K_pseudo_PP;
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
    case UpdateMethod::kExact:
      return "exact";
    case UpdateMethod::kSchur:
      return "schur";
    case UpdateMethod::kRotationLocked:
      return "rotation_locked";
    case UpdateMethod::kPointMass:
      return "point_mass";
    case UpdateMethod::kFromScratch:
      return "from_scratch";
  }
  return "exact";
}

Mat3 schur_update_vv(const Mat6& K_pseudo, int dof, const Payload& payload, const Mat3& R_WE) {
  require_invertible_K_pseudo(K_pseudo, dof, "schur");
  const Mat6 Lambda = lambda_of(K_pseudo);
  const double m = payload.mass_kg;
  const Mat3 H = hat(R_WE * payload.p_ECm);
  const Mat3 I_W = R_WE * payload.I_Cm_E * R_WE.transpose();
  const Mat3 A = Lambda.topLeftCorner<3, 3>() + m * Mat3::Identity();
  const Mat3 B = Lambda.topRightCorner<3, 3>() - m * H;
  const Mat3 D = Lambda.bottomRightCorner<3, 3>() + I_W + m * H.transpose() * H;
  const Mat3 schur = A - B * D.llt().solve(B.transpose());
  return schur.llt().solve(Mat3::Identity());
}

Mat3 rotation_locked_update_vv(const Mat6& K_pseudo, int dof, double mass_kg) {
  require_invertible_K_pseudo(K_pseudo, dof, "rotation_locked");
  const Mat3 A = lambda_of(K_pseudo).topLeftCorner<3, 3>() + mass_kg * Mat3::Identity();
  return A.llt().solve(Mat3::Identity());
}

Mat3 point_mass_update_vv(const Mat6& K_pseudo, double mass_kg) {
  const Mat3 K_pseudo_vv = K_pseudo.topLeftCorner<3, 3>();
  // (I + m K_pseudo_vv) is invertible for any PSD K_pseudo_vv; K_pseudo_vv (I + m K_pseudo_vv)^-1
  // is symmetric.
  const Mat3 result = (Mat3::Identity() + mass_kg * K_pseudo_vv)
                          .transpose()
                          .partialPivLu()
                          .solve(K_pseudo_vv.transpose())
                          .transpose();
  return 0.5 * (result + result.transpose());
}

MethodMass payload_tip_mass(const Mat6& K_pseudo, const Mat6& K_pseudo_star, int dof,
                            const Payload& payload, const Mat3& R_WE, const Vec3& u,
                            UpdateMethod method) {
  MethodMass out;
  out.method = method;
  out.exact_mass = reflected_mass(K_pseudo_star, u);
  switch (method) {
    case UpdateMethod::kExact:
      out.method_mass = out.exact_mass;
      break;
    case UpdateMethod::kSchur:
      out.method_mass = mass_from_vv(schur_update_vv(K_pseudo, dof, payload, R_WE), u);
      break;
    case UpdateMethod::kRotationLocked:
      out.method_mass = mass_from_vv(rotation_locked_update_vv(K_pseudo, dof, payload.mass_kg), u);
      break;
    case UpdateMethod::kPointMass:
      out.method_mass = mass_from_vv(point_mass_update_vv(K_pseudo, payload.mass_kg), u);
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
