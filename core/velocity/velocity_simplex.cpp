// The velocity linear programs set up for the bounded-variable simplex of box_lp.cpp.
#include <string>

#include "core/velocity/velocity_internal.hpp"

namespace safetymap::detail {

// The linear programs. Variables x = [t, s_1..s_n] with t = v / v_scale >= 0 and s_i = qd_i /
// qd_max_i in [-1, 1]; maximise t subject to rows [-b v_scale, J_row diag(qd_max)] x = 0:
// J_P,v with b = u; for kZero also J_w with b = 0; for kAxis e1^T J_w and e2^T J_w (e1, e2
// orthonormal, both orthogonal to the axis) with b = 0. See docs/velocity.md.
void solve_by_simplex(BoxLp& lp, OmegaConstraint omega, const Eigen::Ref<const Mat6X>& J_WP,
                      const Eigen::Ref<const VecX>& qd_max, const Vec3& u, const Vec3& axis,
                      double v_scale, VelocityResult& result) {
  const int n = static_cast<int>(J_WP.cols());
  lp.reset(n + 1);
  for (int i = 0; i < 3; ++i) {
    double* row = lp.next_row();
    row[0] = -u[i] * v_scale;
    for (int j = 0; j < n; ++j) row[1 + j] = J_WP(i, j) * qd_max[j];
    lp.commit_row(kZeroRowTol * v_scale);
  }
  if (omega != OmegaConstraint::kFree) {
    double w_scale = 0.0;  // sum_j |J_w column j|_1 qd_max_j, the scale of the angular rows
    for (int j = 0; j < n; ++j) w_scale += J_WP.col(j).tail<3>().lpNorm<1>() * qd_max[j];
    if (omega == OmegaConstraint::kZero) {
      for (int i = 3; i < 6; ++i) {
        double* row = lp.next_row();
        row[0] = 0.0;
        for (int j = 0; j < n; ++j) row[1 + j] = J_WP(i, j) * qd_max[j];
        lp.commit_row(kZeroRowTol * w_scale);
      }
    } else {
      // Angular velocity parallel to the axis: no component along e1, e2 (orthogonal to it).
      const Vec3 e1 = axis.unitOrthogonal();
      const Vec3 e2 = axis.cross(e1);
      for (const Vec3& e : {e1, e2}) {
        double* row = lp.next_row();
        row[0] = 0.0;
        for (int j = 0; j < n; ++j) row[1 + j] = e.dot(J_WP.col(j).tail<3>()) * qd_max[j];
        lp.commit_row(kZeroRowTol * w_scale);
      }
    }
  }

  const BoxLp::Outcome outcome = lp.solve();
  result.iterations = lp.iterations();
  if (outcome != BoxLp::Outcome::kOptimal) {
    result.status = VelocityStatus::kNumericalFailure;
    result.message =
        outcome == BoxLp::Outcome::kIterationLimit
            ? "simplex iteration limit " + std::to_string(lp.max_iterations()) + " reached"
            : std::string("unbounded ray in the velocity LP");
    return;
  }
  for (int j = 0; j < n; ++j) result.joint_velocity[j] = lp.value(1 + j) * qd_max[j];
  finish(J_WP, qd_max, u, lp.value(0) * v_scale, v_scale, result);
}

}  // namespace safetymap::detail
