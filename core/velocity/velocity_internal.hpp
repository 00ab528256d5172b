#pragma once
// Internal to core/velocity: what the API (velocity.cpp), the closed forms
// (velocity_closed_form.cpp) and the simplex set-up (velocity_simplex.cpp) share. The LP works on
// x = [v / v_scale, qd / qd_max] with v_scale = sum_i |J_P,v column i|_1 qd_max_i >= any speed of
// P, so every variable is of order one and the tolerances (docs/velocity.md, "Tolerances") are
// relative.
#include <cmath>
#include <limits>

#include "core/velocity/box_lp.hpp"
#include "core/velocity/velocity.hpp"

namespace safetymap::detail {

constexpr double kZeroRowTol = 1e-12;      // row dropped if |row| <= this * its group scale
constexpr double kUnreachableTol = 1e-12;  // v / v_scale at or below this counts as 0
constexpr double kSaturationTol = 1e-9;    // |qd_i| >= qd_max_i (1 - this) is saturated
constexpr double kInf = std::numeric_limits<double>::infinity();

// sum_i |J_P,v column i|_1 qd_max_i: an upper bound on any speed of P (no square roots).
inline double speed_scale(const Eigen::Ref<const Mat6X>& J_WP,
                          const Eigen::Ref<const VecX>& qd_max) {
  double scale = 0.0;
  for (Eigen::Index j = 0; j < J_WP.cols(); ++j) {
    scale += (std::abs(J_WP(0, j)) + std::abs(J_WP(1, j)) + std::abs(J_WP(2, j))) * qd_max[j];
  }
  return scale;
}

// Fills velocity, off-axis part (given), saturated set and status; the joint velocities are
// already in result.
inline void finish_with_off_axis(const Eigen::Ref<const VecX>& qd_max, double v, double v_scale,
                                 double off_axis, VelocityResult& result) {
  const auto n = qd_max.size();
  if (!(v > kUnreachableTol * v_scale)) {
    result.status = VelocityStatus::kUnreachable;
    result.velocity_mps = 0.0;
    result.off_axis_mps = 0.0;
    result.joint_velocity.setZero(n);
    result.num_saturated = 0;
    return;
  }
  result.status = VelocityStatus::kOptimal;
  result.velocity_mps = v;
  result.off_axis_mps = off_axis;
  int saturated = 0;  // branch-free: whether a joint saturates is unpredictable
  for (Eigen::Index i = 0; i < n; ++i) {
    result.saturated_joints[saturated] = static_cast<int>(i);
    saturated += std::abs(result.joint_velocity[i]) >= qd_max[i] * (1.0 - kSaturationTol);
  }
  if (saturated < n) result.saturated_joints[saturated] = 0;  // the one slot written past the end
  result.num_saturated = saturated;
}

// finish_with_off_axis with the off-axis part |J_P,v qd - v u| computed here.
inline void finish(const Eigen::Ref<const Mat6X>& J_WP, const Eigen::Ref<const VecX>& qd_max,
                   const Vec3& u, double v, double v_scale, VelocityResult& result) {
  Vec3 v_WP = Vec3::Zero();
  for (Eigen::Index j = 0; j < J_WP.cols(); ++j) {
    v_WP += J_WP.col(j).head<3>() * result.joint_velocity[j];
  }
  finish_with_off_axis(qd_max, v, v_scale, (v_WP - v * u).norm(), result);
}

/// The closed form of `omega` for the common cases (docs/velocity.md, "Closed forms";
/// velocity_closed_form.cpp): fills result and returns true, or returns false whenever its
/// preconditions are not met clearly; the caller then runs the simplex, so both paths solve the
/// same linear program. u and axis are unit vectors, v_scale = speed_scale(J_WP, qd_max) > 0,
/// result.joint_velocity has n entries.
bool solve_by_closed_form(OmegaConstraint omega, const Eigen::Ref<const Mat6X>& J_WP,
                          const Eigen::Ref<const VecX>& qd_max, const Vec3& u, const Vec3& axis,
                          double v_scale, VelocityResult& result);

/// The linear program of `omega` by the bounded-variable simplex (velocity_simplex.cpp), with
/// the same preconditions as the closed forms. Fills result (status kNumericalFailure with a
/// message if the simplex fails).
void solve_by_simplex(BoxLp& lp, OmegaConstraint omega, const Eigen::Ref<const Mat6X>& J_WP,
                      const Eigen::Ref<const VecX>& qd_max, const Vec3& u, const Vec3& axis,
                      double v_scale, VelocityResult& result);

}  // namespace safetymap::detail
