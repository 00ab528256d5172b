#include "core/velocity/velocity.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "core/common/error.hpp"
#include "core/velocity/velocity_internal.hpp"

namespace safetymap {
namespace {

using detail::finish;
using detail::kInf;
using detail::speed_scale;

constexpr double kUnitTol = 1e-6;   // | |u| - 1 | accepted for a "unit" vector
constexpr double kPinvTol = 1e-10;  // pinv: |R_kk| <= this * |R_00| counts as rank loss

std::string format_vec3(const Vec3& a) {
  return "(" + format_number(a.x()) + ", " + format_number(a.y()) + ", " + format_number(a.z()) +
         ")";
}

// 0 when every entry of J_WP is finite, else NaN: x * 0 is 0 for every finite x and NaN for inf
// and NaN, so the whole matrix costs one branch.
double nonfinite_poison(const Eigen::Ref<const Mat6X>& J_WP) {
  double poison = 0.0;
  for (Eigen::Index j = 0; j < J_WP.cols(); ++j) {
    const auto x = J_WP.col(j);
    poison += ((x[0] * 0.0 + x[1] * 0.0) + (x[2] * 0.0 + x[3] * 0.0)) + (x[4] * 0.0 + x[5] * 0.0);
  }
  return poison;
}

// Empty string when the input is valid, otherwise a message naming the field and value.
std::string check_jacobian(const Eigen::Ref<const Mat6X>& J_WP) {
  const auto n = J_WP.cols();
  if (n < 1 || n > kVelocityMaxDof) {
    return "J_P has " + std::to_string(n) + " columns; need 1 to " +
           std::to_string(kVelocityMaxDof) + " joints";
  }
  if (nonfinite_poison(J_WP) == 0.0) return {};
  for (Eigen::Index j = 0; j < n; ++j) {
    for (Eigen::Index i = 0; i < 6; ++i) {
      if (!std::isfinite(J_WP(i, j))) {
        return "J_P(" + std::to_string(i) + ", " + std::to_string(j) +
               ") = " + format_number(J_WP(i, j)) + " is not finite";
      }
    }
  }
  return {};
}

std::string check_unit(const char* name, const Vec3& a) {
  const double norm = a.norm();
  if (!std::isfinite(norm) || std::abs(norm - 1.0) > kUnitTol) {
    return std::string(name) + " = " + format_vec3(a) + " is not a unit vector";
  }
  return {};
}

// True only when the detailed checks below would find nothing: one pass, no strings, no square
// roots (the common case). It is stricter than they are on |u|, so they decide whenever this
// returns false.
bool input_surely_valid(const Eigen::Ref<const Mat6X>& J_WP, const Eigen::Ref<const VecX>& qd_max,
                        const Vec3& u, const Vec3* axis) {
  const auto n = J_WP.cols();
  if (n < 1 || n > kVelocityMaxDof || qd_max.size() != n) return false;
  double poison = nonfinite_poison(J_WP), smallest_limit = kInf;
  for (Eigen::Index j = 0; j < n; ++j) {
    poison += qd_max[j] * 0.0;
    smallest_limit = std::min(smallest_limit, qd_max[j]);
  }
  // | |a|^2 - 1 | <= kUnitTol implies | |a| - 1 | <= kUnitTol.
  const auto unit = [](const Vec3& a) { return std::abs(a.squaredNorm() - 1.0) <= kUnitTol; };
  return poison == 0.0 && smallest_limit > 0.0 && unit(u) && (axis == nullptr || unit(*axis));
}

std::string check_input(const Eigen::Ref<const Mat6X>& J_WP, const Eigen::Ref<const VecX>& qd_max,
                        const Vec3& u, const Vec3* axis) {
  if (input_surely_valid(J_WP, qd_max, u, axis)) return {};
  if (std::string m = check_jacobian(J_WP); !m.empty()) return m;
  if (qd_max.size() != J_WP.cols()) {
    return "qd_max has " + std::to_string(qd_max.size()) + " entries but J_P has " +
           std::to_string(J_WP.cols()) + " columns";
  }
  for (Eigen::Index i = 0; i < qd_max.size(); ++i) {
    if (!std::isfinite(qd_max[i]) || qd_max[i] <= 0.0) {
      return "qd_max[" + std::to_string(i) + "] = " + format_number(qd_max[i]) +
             " must be positive and finite";
    }
  }
  if (std::string m = check_unit("u", u); !m.empty()) return m;
  if (axis != nullptr) return check_unit("axis", *axis);
  return {};
}

VelocityResult invalid(std::string message) {
  VelocityResult result;
  result.status = VelocityStatus::kInvalidInput;
  result.message = std::move(message);
  return result;
}

VelocityResult worst_case_unchecked(const Eigen::Ref<const Mat6X>& J_WP,
                                    const Eigen::Ref<const VecX>& qd_max, const Vec3& u) {
  const auto n = J_WP.cols();
  VelocityResult result;
  result.joint_velocity.resize(n);
  double v = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double g = u.dot(J_WP.col(i).head<3>());  // (u^T J_P,v)_i
    result.joint_velocity[i] = g > 0.0 ? qd_max[i] : (g < 0.0 ? -qd_max[i] : 0.0);
    v += std::abs(g) * qd_max[i];
  }
  finish(J_WP, qd_max, u, v, speed_scale(J_WP, qd_max), result);
  return result;
}

// Minimum-norm least-squares solution qd of J_P,v qd = u by a complete orthogonal
// decomposition: Householder QR with column pivoting of A = J_P,v^T (n x 3), A P = Q R, rank r
// where |R_kk| > kPinvTol |R_00|. Then J_P,v qd = P R^T Q^T qd, so qd = Q [z; 0] with z the
// least-squares solution of R_r^T z = P^T u (R_r: the first r rows of R). Fixed-capacity.
void min_norm_solution(const Eigen::Ref<const Mat6X>& J_WP, const Vec3& u, JointVector& qd) {
  const int n = static_cast<int>(J_WP.cols());
  std::array<std::array<double, kVelocityMaxDof>, 3> a;  // columns of A = rows of J_P,v
  for (int c = 0; c < 3; ++c)
    for (int i = 0; i < n; ++i) a[c][i] = J_WP(c, i);
  std::array<int, 3> perm = {0, 1, 2};
  std::array<double, 3> diag{}, beta{};
  int r = 0;
  double r00 = 0.0;
  for (int k = 0; k < std::min(n, 3); ++k) {
    int best = k;
    double best2 = -1.0;
    for (int c = k; c < 3; ++c) {
      double norm2 = 0.0;
      for (int i = k; i < n; ++i) norm2 += a[perm[c]][i] * a[perm[c]][i];
      if (norm2 > best2) {
        best2 = norm2;
        best = c;
      }
    }
    const double norm = std::sqrt(best2);
    if (k == 0) r00 = norm;
    if (!(norm > kPinvTol * r00)) break;
    std::swap(perm[k], perm[best]);
    auto& x = a[perm[k]];  // becomes the Householder vector h (h_k = x_k - alpha)
    diag[k] = x[k] > 0.0 ? -norm : norm;
    x[k] -= diag[k];
    double hh = 0.0;
    for (int i = k; i < n; ++i) hh += x[i] * x[i];
    beta[k] = 2.0 / hh;
    for (int c = k + 1; c < 3; ++c) {
      auto& y = a[perm[c]];
      double dot = 0.0;
      for (int i = k; i < n; ++i) dot += x[i] * y[i];
      const double f = beta[k] * dot;
      for (int i = k; i < n; ++i) y[i] -= f * x[i];
    }
    r = k + 1;
  }
  qd.setZero(n);
  if (r == 0) return;
  // Row k of a column is final once reflector k is applied; perm is final only now.
  Mat3 R = Mat3::Zero();  // R(k, c): row k of R, pivoted column c
  for (int k = 0; k < r; ++k) {
    R(k, k) = diag[k];
    for (int c = k + 1; c < 3; ++c) R(k, c) = a[perm[c]][k];
  }
  // Least squares M z = b with M = R_r^T (3 x r, lower trapezoidal), b = P^T u.
  const Vec3 b(u[perm[0]], u[perm[1]], u[perm[2]]);
  std::array<double, 3> z{};
  if (r == 3) {  // square lower-triangular system
    z[0] = b[0] / R(0, 0);
    z[1] = (b[1] - R(0, 1) * z[0]) / R(1, 1);
    z[2] = (b[2] - R(0, 2) * z[0] - R(1, 2) * z[1]) / R(2, 2);
  } else {  // r = 1 or 2: small least squares by (modified) Gram-Schmidt on the columns of M
    const Vec3 m0 = R.row(0).transpose();
    const Vec3 q0 = m0 / m0.norm();
    if (r == 1) {
      z[0] = q0.dot(b) / m0.norm();
    } else {
      const Vec3 m1 = R.row(1).transpose();
      Vec3 w = m1 - q0.dot(m1) * q0;
      w -= q0.dot(w) * q0;  // re-orthogonalise once
      const Vec3 q1 = w / w.norm();
      // [m0 m1] = [q0 q1] [[|m0|, q0.m1], [0, q1.m1]]: back substitution.
      z[1] = q1.dot(b) / q1.dot(m1);
      z[0] = (q0.dot(b) - q0.dot(m1) * z[1]) / m0.norm();
    }
  }
  // qd = Q [z; 0] = H_0 H_1 ... H_{r-1} [z; 0].
  for (int k = 0; k < r; ++k) qd[k] = z[k];
  for (int k = r - 1; k >= 0; --k) {
    const auto& h = a[perm[k]];
    double dot = 0.0;
    for (int i = k; i < n; ++i) dot += h[i] * qd[i];
    const double f = beta[k] * dot;
    for (int i = k; i < n; ++i) qd[i] -= f * h[i];
  }
}

VelocityResult pseudo_inverse_unchecked(const Eigen::Ref<const Mat6X>& J_WP,
                                        const Eigen::Ref<const VecX>& qd_max, const Vec3& u) {
  const auto n = J_WP.cols();
  VelocityResult result;
  min_norm_solution(J_WP, u, result.joint_velocity);
  // Scale so that the most loaded joint saturates.
  double scale = kInf;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double qd = std::abs(result.joint_velocity[i]);
    if (qd > 0.0) scale = std::min(scale, qd_max[i] / qd);
  }
  double v = 0.0;
  if (std::isfinite(scale)) {
    result.joint_velocity *= scale;
    for (Eigen::Index j = 0; j < n; ++j) {
      v += u.dot(J_WP.col(j).head<3>()) * result.joint_velocity[j];
    }
  }
  finish(J_WP, qd_max, u, v, speed_scale(J_WP, qd_max), result);
  return result;
}

}  // namespace

const char* to_string(VelocityStatus status) {
  switch (status) {
    case VelocityStatus::kOptimal:
      return "optimal";
    case VelocityStatus::kUnreachable:
      return "unreachable";
    case VelocityStatus::kInvalidInput:
      return "invalid input";
    case VelocityStatus::kNumericalFailure:
      return "numerical failure";
  }
  return "?";
}

const char* to_string(OmegaConstraint omega) {
  switch (omega) {
    case OmegaConstraint::kZero:
      return "omega_zero";
    case OmegaConstraint::kFree:
      return "omega_free";
    case OmegaConstraint::kAxis:
      return "omega_axis";
  }
  return "?";
}

VelocityResult VelocitySolver::solve_unchecked(OmegaConstraint omega,
                                               const Eigen::Ref<const Mat6X>& J_WP,
                                               const Eigen::Ref<const VecX>& qd_max, const Vec3& u,
                                               const Vec3& axis) {
  ++linear_programs_solved_;
  VelocityResult result;
  result.joint_velocity.setZero(J_WP.cols());
  const double v_scale = speed_scale(J_WP, qd_max);
  if (v_scale == 0.0) {  // P does not move at all
    finish(J_WP, qd_max, u, 0.0, v_scale, result);
    return result;
  }
  if (closed_forms_ &&
      detail::solve_by_closed_form(omega, J_WP, qd_max, u, axis, v_scale, result)) {
    return result;
  }
  detail::solve_by_simplex(lp_, omega, J_WP, qd_max, u, axis, v_scale, result);
  return result;
}

VelocityResult VelocitySolver::solve(OmegaConstraint omega, const Eigen::Ref<const Mat6X>& J_WP,
                                     const Eigen::Ref<const VecX>& qd_max, const Vec3& u,
                                     const Vec3& axis) {
  const Vec3* checked_axis = omega == OmegaConstraint::kAxis ? &axis : nullptr;
  if (std::string m = check_input(J_WP, qd_max, u, checked_axis); !m.empty()) {
    return invalid(std::move(m));
  }
  return solve_unchecked(omega, J_WP, qd_max, u.normalized(),
                         omega == OmegaConstraint::kAxis ? axis.normalized() : axis);
}

VelocityModes VelocitySolver::all_modes(const Eigen::Ref<const Mat6X>& J_WP,
                                        const Eigen::Ref<const VecX>& qd_max, const Vec3& u,
                                        const std::optional<Vec3>& axis) {
  VelocityModes modes;
  if (std::string m = check_input(J_WP, qd_max, u, axis ? &*axis : nullptr); !m.empty()) {
    modes.omega_zero = invalid(m);
    modes.omega_free = modes.omega_zero;
    if (axis) modes.omega_axis = modes.omega_zero;
    modes.pseudo_inverse = modes.omega_zero;
    modes.worst_case_component = modes.omega_zero;
    return modes;
  }
  const Vec3 u_unit = u.normalized();
  modes.omega_zero = solve_unchecked(OmegaConstraint::kZero, J_WP, qd_max, u_unit, Vec3::UnitZ());
  modes.omega_free = solve_unchecked(OmegaConstraint::kFree, J_WP, qd_max, u_unit, Vec3::UnitZ());
  if (axis) {
    modes.omega_axis =
        solve_unchecked(OmegaConstraint::kAxis, J_WP, qd_max, u_unit, axis->normalized());
  }
  modes.pseudo_inverse = pseudo_inverse_unchecked(J_WP, qd_max, u_unit);
  modes.worst_case_component = worst_case_unchecked(J_WP, qd_max, u_unit);
  return modes;
}

VelocityResult max_velocity(OmegaConstraint omega, const Eigen::Ref<const Mat6X>& J_WP,
                            const Eigen::Ref<const VecX>& qd_max, const Vec3& u, const Vec3& axis) {
  VelocitySolver solver;
  return solver.solve(omega, J_WP, qd_max, u, axis);
}

VelocityModes max_velocity_all_modes(const Eigen::Ref<const Mat6X>& J_WP,
                                     const Eigen::Ref<const VecX>& qd_max, const Vec3& u,
                                     const std::optional<Vec3>& axis) {
  VelocitySolver solver;
  return solver.all_modes(J_WP, qd_max, u, axis);
}

VelocityResult worst_case_component(const Eigen::Ref<const Mat6X>& J_WP,
                                    const Eigen::Ref<const VecX>& qd_max, const Vec3& u) {
  if (std::string m = check_input(J_WP, qd_max, u, nullptr); !m.empty()) {
    return invalid(std::move(m));
  }
  return worst_case_unchecked(J_WP, qd_max, u.normalized());
}

VelocityResult pseudo_inverse(const Eigen::Ref<const Mat6X>& J_WP,
                              const Eigen::Ref<const VecX>& qd_max, const Vec3& u) {
  if (std::string m = check_input(J_WP, qd_max, u, nullptr); !m.empty()) {
    return invalid(std::move(m));
  }
  return pseudo_inverse_unchecked(J_WP, qd_max, u.normalized());
}

VelocityResult lever_arm(const Eigen::Ref<const Mat6X>& J_WP, const VelocityResult& tip_optimum,
                         const Vec3& u) {
  if (tip_optimum.status == VelocityStatus::kInvalidInput ||
      tip_optimum.status == VelocityStatus::kNumericalFailure) {
    return invalid("tip_optimum has status '" + std::string(to_string(tip_optimum.status)) +
                   "': " + tip_optimum.message);
  }
  if (std::string m = check_jacobian(J_WP); !m.empty()) return invalid(std::move(m));
  if (tip_optimum.joint_velocity.size() != J_WP.cols()) {
    return invalid("tip_optimum.joint_velocity has " +
                   std::to_string(tip_optimum.joint_velocity.size()) + " entries but J_P has " +
                   std::to_string(J_WP.cols()) + " columns");
  }
  if (std::string m = check_unit("u", u); !m.empty()) return invalid(std::move(m));
  const Vec3 u_unit = u.normalized();

  VelocityResult result = tip_optimum;
  result.iterations = 0;
  if (tip_optimum.status == VelocityStatus::kUnreachable) {
    result.velocity_mps = 0.0;
    result.off_axis_mps = 0.0;
    return result;
  }
  const Vec3 v_WP = J_WP.topRows<3>() * tip_optimum.joint_velocity;
  result.velocity_mps = u_unit.dot(v_WP);
  result.off_axis_mps = (v_WP - result.velocity_mps * u_unit).norm();
  result.status =
      result.velocity_mps > 0.0 ? VelocityStatus::kOptimal : VelocityStatus::kUnreachable;
  return result;
}

}  // namespace safetymap
