#pragma once
// Maximum Cartesian velocity of a point P along a unit direction u under joint velocity limits
// (paper section IV, docs/physics.md section 6). The three linear programs are solved exactly
// (rank-revealing elimination, then a dense bounded-variable primal simplex: docs/velocity.md);
// the estimates are closed form.
//
// Every entry point checks its input and reports a bad one as status kInvalidInput with a message
// naming the field and value; nothing here throws. Nothing allocates on the heap unless the input
// is invalid (the message) or the caller passes a matrix that must be converted to Mat6X.
#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>

#include "core/common/types.hpp"
#include "core/velocity/box_lp.hpp"

namespace safetymap {

/// Largest number of joints the velocity solvers accept (fixed-capacity buffers).
inline constexpr int kVelocityMaxDof = detail::BoxLp::kMaxVars - 1;

/// A joint-space vector with fixed capacity: no heap allocation.
using JointVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kVelocityMaxDof, 1>;

/// Constraint on the angular velocity w of the body carrying P.
enum class OmegaConstraint {
  kZero,  ///< paper problem 1: J_P qd = [v u; 0]
  kFree,  ///< paper problem 2: J_P,v qd = v u
  kAxis,  ///< J_P,v qd = v u and J_w qd = s * axis for a free scalar s
};

enum class VelocityStatus {
  kOptimal,           ///< velocity_mps > 0 (for the estimates: computed and positive)
  kUnreachable,       ///< v = 0 is the optimum: P cannot move along u under this constraint
  kInvalidInput,      ///< see message
  kNumericalFailure,  ///< iteration cap or unbounded ray in the simplex (never observed)
};

const char* to_string(VelocityStatus status);
const char* to_string(OmegaConstraint omega);

struct VelocityResult {
  VelocityStatus status = VelocityStatus::kInvalidInput;
  /// Speed of P along u in m/s (lever_arm: a component, may be negative).
  double velocity_mps = 0.0;
  /// |J_P,v qd - v u| in m/s: the motion of P off the u axis. A residual (~1e-15 relative) for
  /// the linear programs, a real off-axis speed for the estimates.
  double off_axis_mps = 0.0;
  /// The joint velocities that realise velocity_mps (n entries; zero when unreachable).
  JointVector joint_velocity;
  /// Indices of joints with |qd_i| >= qd_max_i * (1 - 1e-9), ascending.
  std::array<int, kVelocityMaxDof> saturated_joints{};
  int num_saturated = 0;
  /// Number of simplex iterations (bound flips + pivots); 0 for the estimates.
  int iterations = 0;
  /// Empty unless status is kInvalidInput or kNumericalFailure.
  std::string message;

  bool ok() const { return status == VelocityStatus::kOptimal; }
  std::span<const int> saturated() const {
    return {saturated_joints.data(), static_cast<std::size_t>(num_saturated)};
  }
};

/// Every figure for one point and one direction, from one call.
struct VelocityModes {
  VelocityResult omega_zero;
  VelocityResult omega_free;
  std::optional<VelocityResult> omega_axis;  ///< set only when an axis was given
  VelocityResult pseudo_inverse;
  VelocityResult worst_case_component;
};

/// Reusable solver with preallocated (fixed-capacity) buffers. Not thread-safe: use one per
/// thread. All inputs: J_WP is the 6 x n point Jacobian of P (rows vx vy vz wx wy wz, W axes),
/// qd_max the n joint velocity limits (> 0, finite), u and axis unit vectors in W axes
/// (accepted when |norm - 1| <= 1e-6, then normalised).
class VelocitySolver {
 public:
  VelocitySolver() = default;

  /// Closed forms on (default): omega_zero and omega_axis with six or seven well-conditioned
  /// joints and omega_free with a rank-3 J_P,v skip the simplex (docs/velocity.md). Off: always
  /// the simplex (tests, benches).
  void use_closed_forms(bool enabled) { closed_forms_ = enabled; }

  /// Linear programs this solver has solved (one per solve(), three per all_modes() with an
  /// axis, two without), by closed form or simplex: proof of work shared or avoided.
  std::uint64_t linear_programs_solved() const { return linear_programs_solved_; }

  /// Exact maximum of v for one angular constraint (axis is used only by kAxis).
  VelocityResult solve(OmegaConstraint omega, const Eigen::Ref<const Mat6X>& J_WP,
                       const Eigen::Ref<const VecX>& qd_max, const Vec3& u,
                       const Vec3& axis = Vec3::UnitZ());

  VelocityResult omega_zero(const Eigen::Ref<const Mat6X>& J_WP,
                            const Eigen::Ref<const VecX>& qd_max, const Vec3& u) {
    return solve(OmegaConstraint::kZero, J_WP, qd_max, u);
  }
  VelocityResult omega_free(const Eigen::Ref<const Mat6X>& J_WP,
                            const Eigen::Ref<const VecX>& qd_max, const Vec3& u) {
    return solve(OmegaConstraint::kFree, J_WP, qd_max, u);
  }
  VelocityResult omega_axis(const Eigen::Ref<const Mat6X>& J_WP,
                            const Eigen::Ref<const VecX>& qd_max, const Vec3& u, const Vec3& axis) {
    return solve(OmegaConstraint::kAxis, J_WP, qd_max, u, axis);
  }

  /// omega_zero, omega_free, omega_axis (if axis is given), pseudo_inverse and
  /// worst_case_component at one point. Input is checked once.
  VelocityModes all_modes(const Eigen::Ref<const Mat6X>& J_WP, const Eigen::Ref<const VecX>& qd_max,
                          const Vec3& u, const std::optional<Vec3>& axis = std::nullopt);

 private:
  VelocityResult solve_unchecked(OmegaConstraint omega, const Eigen::Ref<const Mat6X>& J_WP,
                                 const Eigen::Ref<const VecX>& qd_max, const Vec3& u,
                                 const Vec3& axis);

  detail::BoxLp lp_;
  bool closed_forms_ = true;
  std::uint64_t linear_programs_solved_ = 0;
};

/// Exact maximum of v (convenience wrapper around a stack VelocitySolver; no heap allocation).
VelocityResult max_velocity(OmegaConstraint omega, const Eigen::Ref<const Mat6X>& J_WP,
                            const Eigen::Ref<const VecX>& qd_max, const Vec3& u,
                            const Vec3& axis = Vec3::UnitZ());

/// One call for every figure at one point (convenience wrapper).
VelocityModes max_velocity_all_modes(const Eigen::Ref<const Mat6X>& J_WP,
                                     const Eigen::Ref<const VecX>& qd_max, const Vec3& u,
                                     const std::optional<Vec3>& axis = std::nullopt);

/// Upper bound over the joint box alone: v = sum_i |(u^T J_P,v)_i| qd_max_i, qd_i =
/// sign((u^T J_P,v)_i) qd_max_i (0 where the coefficient is 0). Ignores where else P moves.
VelocityResult worst_case_component(const Eigen::Ref<const Mat6X>& J_WP,
                                    const Eigen::Ref<const VecX>& qd_max, const Vec3& u);

/// qd = J_P,v^+ u (minimum-norm least squares by a complete orthogonal decomposition; rank from
/// a column-pivoted QR of J_P,v^T, |R_kk| <= 1e-10 |R_00| counted as zero), scaled
/// so that the most loaded joint saturates; v = u^T J_P,v qd, off_axis = |J_P,v qd - v u|
/// (non-zero only if u is outside the range of J_P,v).
VelocityResult pseudo_inverse(const Eigen::Ref<const Mat6X>& J_WP,
                              const Eigen::Ref<const VecX>& qd_max, const Vec3& u);

/// Lever-arm estimate: maps the tip optimum qd*_E (tip_optimum, from omega_zero or omega_free at
/// E) to P: v_lever = u^T J_P,v qd*_E, off_axis = |J_P,v qd*_E - v_lever u|. Keeps the tip's
/// joint velocities and saturated set. Status kUnreachable when v_lever <= 0.
VelocityResult lever_arm(const Eigen::Ref<const Mat6X>& J_WP, const VelocityResult& tip_optimum,
                         const Vec3& u);

}  // namespace safetymap
