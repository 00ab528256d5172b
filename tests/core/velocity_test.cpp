// Tests of core/velocity: the three maximum-velocity LPs against brute-force vertex enumeration
// and NLopt SLSQP, the orderings of docs/physics.md section 6, degenerate and analytic cases, and
// every invalid-input message. All random streams use fixed seeds.
#include "core/velocity/velocity.hpp"

#include "core/kinematics/kinematics.hpp"
#include "tests/support/shipped_robots.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <cmath>
#include <limits>
#include <nlopt.hpp>
#include <random>
#include <vector>

namespace safetymap {
namespace {

using ::testing::AllOf;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

constexpr double kRelTol = 1e-9;  // relative agreement required against both references

// ---- random problems ----------------------------------------------------------------------

// Geometric Jacobian of the tip of a random serial chain: revolute columns [z x (p_E - p_i); z],
// about 15 % prismatic columns [z; 0]. Link offsets up to 0.4 m per axis.
Mat6X random_chain_jacobian(std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> link(-0.4, 0.4);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<Vec3> p(n), z(n);
  Vec3 position = Vec3::Zero();
  for (int i = 0; i < n; ++i) {
    position += Vec3(link(rng), link(rng), link(rng));
    p[i] = position;
    z[i] = Vec3(normal(rng), normal(rng), normal(rng)).normalized();
  }
  const Vec3 p_E = position + Vec3(link(rng), link(rng), link(rng));
  Mat6X J(6, n);
  for (int i = 0; i < n; ++i) {
    if (unit(rng) < 0.15) {
      J.col(i) << z[i], Vec3::Zero();
    } else {
      J.col(i) << z[i].cross(p_E - p[i]), z[i];
    }
  }
  return J;
}

Eigen::VectorXd random_limits(std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> limit(0.5, 3.0);
  Eigen::VectorXd qd_max(n);
  for (int i = 0; i < n; ++i) qd_max[i] = limit(rng);
  return qd_max;
}

Vec3 random_unit(std::mt19937& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  return Vec3(normal(rng), normal(rng), normal(rng)).normalized();
}

// The equality rows C [v; s] = 0 of a mode with s = qd / qd_max (written independently of the
// solver's own construction).
MatX constraint_rows(OmegaConstraint omega, const Mat6X& J, const Eigen::VectorXd& qd_max,
                     const Vec3& u, const Vec3& axis) {
  const int n = static_cast<int>(J.cols());
  MatX rows;
  Eigen::VectorXd b;
  if (omega == OmegaConstraint::kZero) {
    rows = J;
    b = (Vec6() << u, Vec3::Zero()).finished();
  } else if (omega == OmegaConstraint::kFree) {
    rows = J.topRows<3>();
    b = u;
  } else {
    // w x (J_w qd) = 0 <=> J_w qd parallel to w (hat(w) has rank 2).
    rows.resize(6, n);
    rows << J.topRows<3>(), hat(axis) * J.bottomRows<3>();
    b = (Vec6() << u, Vec3::Zero()).finished();
  }
  MatX C(rows.rows(), n + 1);
  C << -b, rows * qd_max.asDiagonal();
  return C;
}

// A joint velocity whose motion satisfies the mode's angular constraint, so that u = J_v qd0 /
// |J_v qd0| is reachable (used to get non-trivial LPs for small n). Empty if none exists.
Eigen::VectorXd constrained_motion(std::mt19937& rng, OmegaConstraint omega, const Mat6X& J,
                                   const Vec3& axis) {
  const int n = static_cast<int>(J.cols());
  MatX A(0, n);
  if (omega == OmegaConstraint::kZero) A = J.bottomRows<3>();
  if (omega == OmegaConstraint::kAxis) A = hat(axis) * J.bottomRows<3>();
  Eigen::VectorXd z(n);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int i = 0; i < n; ++i) z[i] = normal(rng);
  if (A.rows() == 0) return z;
  Eigen::FullPivLU<MatX> lu(A);
  lu.setThreshold(1e-10);
  const MatX N = lu.kernel();
  if (lu.rank() == n || N.cols() == 0 || N.norm() == 0.0) return {};
  Eigen::VectorXd c(N.cols());
  for (Eigen::Index k = 0; k < c.size(); ++k) c[k] = normal(rng);
  return N * c;
}

// ---- reference 1: brute-force vertex enumeration ------------------------------------------

// Every basic solution: choose rank(C) basic variables, put every other s at -1 or +1 (v at 0),
// solve, keep the feasible ones (bounds within 1e-9), take the largest v.
double brute_force(const MatX& C) {
  const int N = static_cast<int>(C.cols());
  Eigen::JacobiSVD<MatX> svd(C, Eigen::ComputeFullV);
  svd.setThreshold(1e-10);
  const int r = static_cast<int>(svd.rank());
  const MatX A = svd.matrixV().leftCols(r).transpose();  // orthonormal basis of the row space
  double best = 0.0;
  std::vector<int> basic(r);
  std::vector<bool> chosen(N, false);
  std::fill(chosen.begin(), chosen.begin() + r, true);
  do {
    std::vector<int> free_vars;
    int k = 0;
    for (int j = 0; j < N; ++j) {
      if (chosen[j]) {
        basic[k++] = j;
      } else if (j > 0) {
        free_vars.push_back(j);
      }
    }
    MatX B(r, r);
    for (int c = 0; c < r; ++c) B.col(c) = A.col(basic[c]);
    Eigen::FullPivLU<MatX> lu(B);
    if (r > 0 && lu.rank() < r) continue;
    const int m = static_cast<int>(free_vars.size());
    for (long pattern = 0; pattern < (1L << m); ++pattern) {
      Eigen::VectorXd x = Eigen::VectorXd::Zero(N);
      for (int i = 0; i < m; ++i) x[free_vars[i]] = (pattern >> i) & 1 ? 1.0 : -1.0;
      if (r > 0) {
        const Eigen::VectorXd xb = lu.solve(-A * x);
        for (int c = 0; c < r; ++c) x[basic[c]] = xb[c];
      }
      bool feasible = x[0] >= -1e-9;
      for (int j = 1; j < N && feasible; ++j) feasible = std::abs(x[j]) <= 1.0 + 1e-9;
      if (feasible) best = std::max(best, x[0]);
    }
  } while (std::prev_permutation(chosen.begin(), chosen.end()));
  return best;
}

// ---- reference 2: NLopt SLSQP -------------------------------------------------------------

struct SlsqpProblem {
  MatX A;  // independent equality rows
};

double slsqp_objective(unsigned n, const double* x, double* grad, void*) {
  if (grad != nullptr) {
    for (unsigned j = 0; j < n; ++j) grad[j] = j == 0 ? 1.0 : 0.0;
  }
  return x[0];
}

void slsqp_equalities(unsigned m, double* result, unsigned n, const double* x, double* grad,
                      void* data) {
  const auto& A = static_cast<const SlsqpProblem*>(data)->A;
  for (unsigned i = 0; i < m; ++i) {
    result[i] = 0.0;
    for (unsigned j = 0; j < n; ++j) {
      result[i] += A(i, j) * x[j];
      if (grad != nullptr) grad[i * n + j] = A(i, j);
    }
  }
}

// Returns the SLSQP optimum of v, or NaN if SLSQP did not report success.
double slsqp(const MatX& C) {
  const int N = static_cast<int>(C.cols());
  Eigen::JacobiSVD<MatX> svd(C, Eigen::ComputeFullV);
  svd.setThreshold(1e-10);
  SlsqpProblem problem{svd.matrixV().leftCols(svd.rank()).transpose()};
  nlopt::opt opt(nlopt::LD_SLSQP, N);
  std::vector<double> lower(N, -1.0), upper(N, 1.0);
  lower[0] = 0.0;
  upper[0] = 1e3;  // far above any speed here
  opt.set_lower_bounds(lower);
  opt.set_upper_bounds(upper);
  opt.set_max_objective(slsqp_objective, nullptr);
  if (problem.A.rows() > 0) {
    opt.add_equality_mconstraint(slsqp_equalities, &problem,
                                 std::vector<double>(problem.A.rows(), 1e-14));
  }
  opt.set_xtol_rel(1e-14);
  opt.set_ftol_rel(1e-15);
  opt.set_maxeval(5000);
  std::vector<double> x(N, 0.0);
  double value = 0.0;
  // SLSQP sometimes stops early on an LP (its quasi-Newton model of a linear objective carries
  // no curvature); restarting from its own answer continues the ascent. Stop when a restart
  // gains less than 1e-13 relative.
  for (int restart = 0; restart < 20; ++restart) {
    const double before = x[0];
    try {
      const nlopt::result code = opt.optimize(x, value);
      if (code == nlopt::MAXEVAL_REACHED) return std::numeric_limits<double>::quiet_NaN();
    } catch (const std::exception&) {
      return std::numeric_limits<double>::quiet_NaN();
    }
    if (x[0] - before <= 1e-13 * std::abs(x[0])) return x[0];
  }
  return std::numeric_limits<double>::quiet_NaN();
}

// ---- checks shared by the comparisons -----------------------------------------------------

// The returned joint velocities are within the limits and realise the reported velocity under
// the mode's constraint; residual tolerance 1e-9 of the speed scale sum |J col| qd_max.
void expect_feasible(OmegaConstraint omega, const Mat6X& J, const Eigen::VectorXd& qd_max,
                     const Vec3& u, const Vec3& axis, const VelocityResult& result) {
  const int n = static_cast<int>(J.cols());
  ASSERT_EQ(result.joint_velocity.size(), n);
  double scale = 0.0;
  for (int i = 0; i < n; ++i) scale += J.col(i).norm() * qd_max[i];
  for (int i = 0; i < n; ++i) {
    EXPECT_LE(std::abs(result.joint_velocity[i]), qd_max[i] * (1.0 + 1e-12)) << "joint " << i;
  }
  const MatX C = constraint_rows(omega, J, qd_max, u, axis);
  Eigen::VectorXd x(n + 1);
  x << result.velocity_mps, result.joint_velocity.cwiseQuotient(qd_max);
  EXPECT_LE((C * x).norm(), 1e-9 * scale);
  EXPECT_LE(result.off_axis_mps, 1e-9 * scale);
}

void expect_rel_near(double actual, double expected, double rel, const std::string& what) {
  EXPECT_LE(std::abs(actual - expected), rel * std::max(std::abs(expected), 1e-300))
      << what << ": actual " << actual << " expected " << expected;
}

constexpr OmegaConstraint kModes[] = {OmegaConstraint::kZero, OmegaConstraint::kFree,
                                      OmegaConstraint::kAxis};

// ---- against brute force ------------------------------------------------------------------

TEST(VelocityLp, MatchesBruteForceVertexEnumeration) {
  std::mt19937 rng(20240601);
  VelocitySolver solver;
  int nontrivial = 0;
  for (int n = 2; n <= 8; ++n) {
    for (int trial = 0; trial < 24; ++trial) {
      const Mat6X J = random_chain_jacobian(rng, n);
      const Eigen::VectorXd qd_max = random_limits(rng, n);
      const Vec3 axis = random_unit(rng);
      for (OmegaConstraint omega : kModes) {
        // Half the trials use a direction the constraint can reach (else small n is trivial).
        Vec3 u = random_unit(rng);
        if (trial % 2 == 1) {
          const Eigen::VectorXd qd0 = constrained_motion(rng, omega, J, axis);
          if (qd0.size() > 0 && (J.topRows<3>() * qd0).norm() > 1e-6) {
            u = (J.topRows<3>() * qd0).normalized();
          }
        }
        SCOPED_TRACE(::testing::Message()
                     << "n=" << n << " trial=" << trial << " mode=" << to_string(omega));
        const VelocityResult result = solver.solve(omega, J, qd_max, u, axis);
        const double expected = brute_force(constraint_rows(omega, J, qd_max, u, axis));
        if (expected == 0.0) {
          EXPECT_EQ(result.status, VelocityStatus::kUnreachable);
          EXPECT_EQ(result.velocity_mps, 0.0);
        } else {
          ++nontrivial;
          EXPECT_EQ(result.status, VelocityStatus::kOptimal);
          expect_rel_near(result.velocity_mps, expected, kRelTol, "v");
        }
        expect_feasible(omega, J, qd_max, u, axis, result);
      }
    }
  }
  EXPECT_GT(nontrivial, 300);  // of 504 cases; the rest are genuinely unreachable
}

// ---- against NLopt SLSQP ------------------------------------------------------------------

TEST(VelocityLp, MatchesNloptSlsqp) {
  std::mt19937 rng(777);
  VelocitySolver solver;
  int compared = 0;
  int skipped = 0;
  for (int trial = 0; trial < 150; ++trial) {
    const int n = 3 + trial % 6;  // 3..8
    const Mat6X J = random_chain_jacobian(rng, n);
    const Eigen::VectorXd qd_max = random_limits(rng, n);
    const Vec3 axis = random_unit(rng);
    const OmegaConstraint omega = kModes[trial % 3];
    Vec3 u = random_unit(rng);
    const Eigen::VectorXd qd0 = constrained_motion(rng, omega, J, axis);
    if (qd0.size() > 0 && (J.topRows<3>() * qd0).norm() > 1e-6) {
      u = (J.topRows<3>() * qd0).normalized();
    }
    const double reference = slsqp(constraint_rows(omega, J, qd_max, u, axis));
    const VelocityResult result = solver.solve(omega, J, qd_max, u, axis);
    if (std::isnan(reference)) {
      ++skipped;
      continue;
    }
    ++compared;
    SCOPED_TRACE(::testing::Message() << "trial=" << trial << " n=" << n);
    expect_rel_near(result.velocity_mps, reference, kRelTol, "v vs SLSQP");
  }
  // SLSQP may stop early (roundoff-limited) on a few cases; it must succeed on most (>= 90 %).
  RecordProperty("slsqp_compared", compared);
  RecordProperty("slsqp_skipped", skipped);
  EXPECT_LE(skipped, 15) << "compared " << compared;
}

// ---- the LP kernel alone --------------------------------------------------------------------

// Pricing by Bland's rule from the first step (normally only a fallback after degenerate
// stalls) must reach the same optimum: random and integer (degenerate) rows, 1e-9 relative.
TEST(VelocityBoxLp, BlandsRuleReachesTheSameOptimum) {
  std::mt19937 rng(555);
  std::uniform_int_distribution<int> entry(-1, 1);
  detail::BoxLp dantzig, bland;
  bland.set_bland_after(0);
  for (int trial = 0; trial < 300; ++trial) {
    const int n = 2 + trial % 7;
    const int m = 1 + trial % 6;
    MatX C(m, n + 1);
    const bool integer = trial % 2 == 0;
    std::normal_distribution<double> normal(0.0, 1.0);
    for (Eigen::Index i = 0; i < C.size(); ++i) {
      C.data()[i] = integer ? entry(rng) : normal(rng);
    }
    // t = 1 with s = s0 is feasible, so the optimum is positive.
    Eigen::VectorXd s0(n);
    for (int j = 0; j < n; ++j) s0[j] = std::uniform_real_distribution<double>(-0.5, 0.5)(rng);
    C.col(0) = -C.rightCols(n) * s0;
    if (C.col(0).norm() < 1e-3) continue;  // t unconstrained: not a velocity problem
    SCOPED_TRACE(::testing::Message() << "trial=" << trial << " m=" << m << " n=" << n);
    for (detail::BoxLp* lp : {&dantzig, &bland}) {
      lp->reset(n + 1);
      for (int i = 0; i < m; ++i) {
        double* row = lp->next_row();
        for (int j = 0; j <= n; ++j) row[j] = C(i, j);
        lp->commit_row(0.0);
      }
      ASSERT_EQ(lp->solve(), detail::BoxLp::Outcome::kOptimal);
    }
    const double expected = brute_force(C);
    EXPECT_GT(expected, 0.0);
    expect_rel_near(dantzig.value(0), expected, kRelTol, "Dantzig");
    expect_rel_near(bland.value(0), expected, kRelTol, "Bland");
    Eigen::VectorXd x(n + 1);
    for (int j = 0; j <= n; ++j) x[j] = bland.value(j);
    EXPECT_LE((C * x).norm(), 1e-9 * C.norm());
  }
}

// ---- orderings and point invariance -------------------------------------------------------

TEST(VelocityLp, OrderingsHold) {
  std::mt19937 rng(4242);
  VelocitySolver solver;
  for (int trial = 0; trial < 300; ++trial) {
    const int n = 3 + trial % 6;
    const Mat6X J = random_chain_jacobian(rng, n);
    const Eigen::VectorXd qd_max = random_limits(rng, n);
    const Vec3 u = random_unit(rng);
    const Vec3 axis = random_unit(rng);
    const VelocityModes m = solver.all_modes(J, qd_max, u, axis);
    ASSERT_TRUE(m.omega_axis.has_value());
    // Nested feasible sets: the inequalities hold exactly up to round-off (1e-12 relative).
    const double slack = 1e-12 * m.worst_case_component.velocity_mps;
    EXPECT_GE(m.worst_case_component.velocity_mps + slack, m.omega_free.velocity_mps);
    EXPECT_GE(m.omega_free.velocity_mps + slack, m.omega_axis->velocity_mps);
    EXPECT_GE(m.omega_axis->velocity_mps + slack, m.omega_zero.velocity_mps);
    // J_P,v has full rank 3 here, so the pseudo-inverse motion is omega_free-feasible.
    EXPECT_GE(m.omega_free.velocity_mps + slack, m.pseudo_inverse.velocity_mps);
    EXPECT_LE(m.pseudo_inverse.off_axis_mps, 1e-9 * m.worst_case_component.velocity_mps);
  }
}

TEST(VelocityLp, OmegaZeroIsTheSameAtEveryPointOfTheBody) {
  std::mt19937 rng(99);
  std::uniform_real_distribution<double> offset(-0.5, 0.5);
  VelocitySolver solver;
  for (int trial = 0; trial < 200; ++trial) {
    const int n = 4 + trial % 5;
    const Mat6X J_WE = random_chain_jacobian(rng, n);
    const Eigen::VectorXd qd_max = random_limits(rng, n);
    Vec3 u = random_unit(rng);
    const Eigen::VectorXd qd0 = constrained_motion(rng, OmegaConstraint::kZero, J_WE, u);
    if (qd0.size() > 0) u = (J_WE.topRows<3>() * qd0).normalized();
    const Vec3 r_W(offset(rng), offset(rng), offset(rng));
    Mat6 T = Mat6::Identity();
    T.topRightCorner<3, 3>() = -hat(r_W);
    const Mat6X J_WP = T * J_WE;
    const VelocityResult tip = solver.omega_zero(J_WE, qd_max, u);
    const VelocityResult point = solver.omega_zero(J_WP, qd_max, u);
    EXPECT_EQ(tip.status, point.status);
    expect_rel_near(point.velocity_mps, tip.velocity_mps, kRelTol, "omega_zero at P vs E");
    // The lever-arm estimate of the omega_zero optimum is exact: P translates with E.
    const VelocityResult lever = lever_arm(J_WP, tip, u);
    expect_rel_near(lever.velocity_mps, tip.velocity_mps, kRelTol, "lever of omega_zero");
    EXPECT_LE(lever.off_axis_mps, 1e-9 * std::max(tip.velocity_mps, 1.0));
  }
}

TEST(VelocityEstimates, LeverArmOfOmegaFreeReportsTheOffAxisPart) {
  std::mt19937 rng(5);
  VelocitySolver solver;
  const Mat6X J_WE = random_chain_jacobian(rng, 6);
  const Eigen::VectorXd qd_max = random_limits(rng, 6);
  const Vec3 u = random_unit(rng);
  Mat6 T = Mat6::Identity();
  T.topRightCorner<3, 3>() = -hat(Vec3(0.1, -0.2, 0.15));
  const Mat6X J_WP = T * J_WE;
  const VelocityResult tip = solver.omega_free(J_WE, qd_max, u);
  ASSERT_TRUE(tip.ok());
  const VelocityResult at_tip = lever_arm(J_WE, tip, u);
  expect_rel_near(at_tip.velocity_mps, tip.velocity_mps, 1e-12, "lever at E");  // same motion
  const VelocityResult lever = lever_arm(J_WP, tip, u);
  const Vec3 v_P = J_WP.topRows<3>() * tip.joint_velocity;
  EXPECT_NEAR(lever.velocity_mps, u.dot(v_P), 1e-12);
  EXPECT_NEAR(lever.off_axis_mps, (v_P - u.dot(v_P) * u).norm(), 1e-12);
  EXPECT_EQ(lever.joint_velocity, tip.joint_velocity);
  EXPECT_EQ(lever.num_saturated, tip.num_saturated);
}

// ---- analytic and degenerate cases --------------------------------------------------------

// Planar 2R arm in the xy-plane, l1 = 0.5 m, l2 = 0.3 m, q = (0, pi/2): tip at (0.5, 0.3).
// J_v columns: z x p_E = (-0.3, 0.5, 0) and z x (p_E - (0.5, 0, 0)) = (-0.3, 0, 0); J_w = z.
Mat6X planar_2r() {
  Mat6X J(6, 2);
  J << -0.3, -0.3, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0;
  return J;
}

TEST(VelocityAnalytic, PlanarTwoLinkArm) {
  const Mat6X J = planar_2r();
  const Eigen::Vector2d qd_max(1.0, 2.0);
  VelocitySolver solver;
  // u = x: y row forces qd1 = 0, then v = 0.3 |qd2| = 0.6 with qd2 = -2.
  const VelocityResult free_x = solver.omega_free(J, qd_max, Vec3::UnitX());
  ASSERT_TRUE(free_x.ok());
  EXPECT_NEAR(free_x.velocity_mps, 0.6, 1e-14);
  EXPECT_NEAR(free_x.joint_velocity[0], 0.0, 1e-14);
  EXPECT_NEAR(free_x.joint_velocity[1], -2.0, 1e-14);
  EXPECT_THAT(std::vector<int>(free_x.saturated().begin(), free_x.saturated().end()),
              ElementsAre(1));
  // u = y: x row forces qd2 = -qd1, v = 0.5 qd1 <= 0.5 (joint 1 limits).
  const VelocityResult free_y = solver.omega_free(J, qd_max, Vec3::UnitY());
  EXPECT_NEAR(free_y.velocity_mps, 0.5, 1e-14);
  EXPECT_NEAR(free_y.joint_velocity[0], 1.0, 1e-14);
  EXPECT_NEAR(free_y.joint_velocity[1], -1.0, 1e-14);
  // u = (x + y)/sqrt2, a = v/sqrt2: qd1 = 2a, qd2 = -16a/3; joint 2 binds at a = 3/8.
  const Vec3 u_xy = Vec3(1.0, 1.0, 0.0).normalized();
  EXPECT_NEAR(solver.omega_free(J, qd_max, u_xy).velocity_mps, 0.375 * std::sqrt(2.0), 1e-14);
  // omega = 0 needs qd2 = -qd1: pure translation along y only.
  EXPECT_EQ(solver.omega_zero(J, qd_max, Vec3::UnitX()).status, VelocityStatus::kUnreachable);
  EXPECT_NEAR(solver.omega_zero(J, qd_max, Vec3::UnitY()).velocity_mps, 0.5, 1e-14);
  // The angular velocity is always along z: axis z is no constraint, axis x means omega = 0.
  EXPECT_NEAR(solver.omega_axis(J, qd_max, u_xy, Vec3::UnitZ()).velocity_mps,
              0.375 * std::sqrt(2.0), 1e-14);
  EXPECT_EQ(solver.omega_axis(J, qd_max, Vec3::UnitX(), Vec3::UnitX()).status,
            VelocityStatus::kUnreachable);
  // Worst case along x: 0.3 * 1 + 0.3 * 2; pseudo-inverse = the unique planar solution.
  EXPECT_NEAR(worst_case_component(J, qd_max, Vec3::UnitX()).velocity_mps, 0.9, 1e-14);
  const VelocityResult pinv = pseudo_inverse(J, qd_max, Vec3::UnitX());
  EXPECT_NEAR(pinv.velocity_mps, 0.6, 1e-12);
  EXPECT_NEAR(pinv.off_axis_mps, 0.0, 1e-12);
}

TEST(VelocityDegenerate, DirectionOutOfThePlaneIsUnreachable) {
  const Mat6X J = planar_2r();
  const Eigen::Vector2d qd_max(1.0, 2.0);
  const VelocityModes m = max_velocity_all_modes(J, qd_max, Vec3::UnitZ(), Vec3::UnitZ());
  for (const VelocityResult* r :
       {&m.omega_zero, &m.omega_free, &*m.omega_axis, &m.pseudo_inverse, &m.worst_case_component}) {
    EXPECT_EQ(r->status, VelocityStatus::kUnreachable);
    EXPECT_EQ(r->velocity_mps, 0.0);
    EXPECT_EQ(r->joint_velocity, Eigen::Vector2d::Zero());
    EXPECT_EQ(r->num_saturated, 0);
  }
  // Slightly out of plane: the in-plane part alone cannot be used either.
  const Vec3 tilted = Vec3(1.0, 0.0, 1e-3).normalized();
  EXPECT_EQ(max_velocity(OmegaConstraint::kFree, J, qd_max, tilted).status,
            VelocityStatus::kUnreachable);
}

TEST(VelocityDegenerate, ZeroJacobianIsUnreachable) {
  const Mat6X J = Mat6X::Zero(6, 3);
  const Eigen::Vector3d qd_max(1.0, 1.0, 1.0);
  for (OmegaConstraint omega : kModes) {
    EXPECT_EQ(max_velocity(omega, J, qd_max, Vec3::UnitX()).status, VelocityStatus::kUnreachable);
  }
}

TEST(VelocityDegenerate, SingleJoint) {
  Mat6X J = Mat6X::Zero(6, 1);
  J(0, 0) = 1.0;  // prismatic along x
  const Eigen::VectorXd qd_max = Eigen::VectorXd::Constant(1, 0.25);
  const VelocityResult r = max_velocity(OmegaConstraint::kZero, J, qd_max, Vec3::UnitX());
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r.velocity_mps, 0.25, 1e-15);
  EXPECT_EQ(r.num_saturated, 1);
  EXPECT_EQ(max_velocity(OmegaConstraint::kFree, J, qd_max, Vec3::UnitY()).status,
            VelocityStatus::kUnreachable);
}

// Duplicate columns act as one joint whose limit is the sum; a zero column is no joint at all.
TEST(VelocityDegenerate, SingularJacobianDuplicateAndZeroColumns) {
  std::mt19937 rng(31);
  VelocitySolver solver;
  for (int trial = 0; trial < 40; ++trial) {
    const int n = 5 + trial % 3;  // 5..7 before duplication
    const Mat6X J = random_chain_jacobian(rng, n);
    const Eigen::VectorXd qd_max = random_limits(rng, n);
    Vec3 u = random_unit(rng);
    const Vec3 axis = random_unit(rng);
    Mat6X J_dup(6, n + 2);
    J_dup << J, J.col(1), Vec6::Zero();
    Eigen::VectorXd qd_dup(n + 2);
    qd_dup << qd_max, 0.7, 1.3;
    Eigen::VectorXd qd_merged = qd_max;
    qd_merged[1] += 0.7;
    for (OmegaConstraint omega : kModes) {
      SCOPED_TRACE(::testing::Message() << "trial=" << trial << " " << to_string(omega));
      const Eigen::VectorXd qd0 = constrained_motion(rng, omega, J, axis);
      if (qd0.size() > 0) u = (J.topRows<3>() * qd0).normalized();
      const VelocityResult dup = solver.solve(omega, J_dup, qd_dup, u, axis);
      const VelocityResult merged = solver.solve(omega, J, qd_merged, u, axis);
      EXPECT_EQ(dup.status, merged.status);
      expect_rel_near(dup.velocity_mps, merged.velocity_mps, kRelTol, "duplicate = merged");
      expect_rel_near(dup.velocity_mps, brute_force(constraint_rows(omega, J_dup, qd_dup, u, axis)),
                      kRelTol, "duplicate vs brute force");
      expect_feasible(omega, J_dup, qd_dup, u, axis, dup);
    }
  }
}

// A stretched-out arm: every joint axis is z and every joint lies on the x axis, so J is
// rank 2 in the plane (exactly singular in v_x).
TEST(VelocityDegenerate, StretchedPlanarArmIsSingular) {
  Mat6X J = Mat6X::Zero(6, 3);
  for (int i = 0; i < 3; ++i) {
    J(1, i) = 1.5 - 0.5 * i;  // z x (p_E - p_i) with p_E = (1.5, 0, 0), p_i = (0.5 i, 0, 0)
    J(5, i) = 1.0;
  }
  const Eigen::Vector3d qd_max(1.0, 1.0, 1.0);
  EXPECT_EQ(max_velocity(OmegaConstraint::kFree, J, qd_max, Vec3::UnitX()).status,
            VelocityStatus::kUnreachable);
  // Along y: 1.5 + 1.0 + 0.5 with all joints at +1.
  EXPECT_NEAR(max_velocity(OmegaConstraint::kFree, J, qd_max, Vec3::UnitY()).velocity_mps, 3.0,
              1e-14);
  // omega = 0: qd3 = -qd1 - qd2, so v = 1.5 qd1 + qd2 + 0.5 qd3 = qd1 + 0.5 qd2 with
  // |qd1 + qd2| <= 1: the optimum is v = 1 at qd = (1, 0, -1).
  const VelocityResult zero = max_velocity(OmegaConstraint::kZero, J, qd_max, Vec3::UnitY());
  EXPECT_NEAR(zero.velocity_mps, 1.0, 1e-14);
  EXPECT_NEAR(zero.joint_velocity[0], 1.0, 1e-14);
  EXPECT_NEAR(zero.joint_velocity[1], 0.0, 1e-14);
  EXPECT_NEAR(zero.joint_velocity[2], -1.0, 1e-14);
}

// Integer Jacobians (entries -1, 0, 1), equal limits and axis-aligned directions: many ties in
// the ratio test and degenerate vertices, the cases that make a simplex cycle. Exact against
// brute force (1e-9 relative), and well below the iteration cap.
TEST(VelocityDegenerate, HighlyDegenerateIntegerProblems) {
  std::mt19937 rng(2718);
  std::uniform_int_distribution<int> entry(-1, 1);
  VelocitySolver solver;
  const Vec3 directions[] = {Vec3::UnitX(), Vec3::UnitY(), Vec3(1.0, 1.0, 0.0).normalized(),
                             Vec3(1.0, -1.0, 1.0).normalized()};
  int nontrivial = 0;
  for (int trial = 0; trial < 240; ++trial) {
    const int n = 2 + trial % 6;
    Mat6X J(6, n);
    for (Eigen::Index i = 0; i < J.size(); ++i) J.data()[i] = entry(rng);
    const Eigen::VectorXd qd_max = Eigen::VectorXd::Ones(n);
    const Vec3 u = directions[trial % 4];
    const Vec3 axis = Vec3::UnitZ();
    for (OmegaConstraint omega : kModes) {
      SCOPED_TRACE(::testing::Message() << "trial=" << trial << " " << to_string(omega));
      const VelocityResult res = solver.solve(omega, J, qd_max, u, axis);
      ASSERT_NE(res.status, VelocityStatus::kNumericalFailure) << res.message;
      EXPECT_LT(res.iterations, 4 * (n + 1));
      const double expected = brute_force(constraint_rows(omega, J, qd_max, u, axis));
      if (expected > 0.0) ++nontrivial;
      EXPECT_NEAR(res.velocity_mps, expected, kRelTol * std::max(expected, 1.0));
      expect_feasible(omega, J, qd_max, u, axis, res);
    }
  }
  EXPECT_GT(nontrivial, 150);
}

TEST(VelocityDegenerate, TinyJointLimit) {
  // 2R arm: joint 2 alone can move the tip along x, and its limit is 1e-9 rad/s.
  const Mat6X J = planar_2r();
  const Eigen::Vector2d qd_max(1.0, 1e-9);
  const VelocityResult r = max_velocity(OmegaConstraint::kFree, J, qd_max, Vec3::UnitX());
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r.velocity_mps, 0.3e-9, 1e-22);
  EXPECT_NEAR(r.joint_velocity[1], -1e-9, 1e-22);
  // Random 7-joint arms with one tiny limit: still exact against brute force.
  std::mt19937 rng(8);
  VelocitySolver solver;
  for (int trial = 0; trial < 20; ++trial) {
    const Mat6X J7 = random_chain_jacobian(rng, 7);
    Eigen::VectorXd qd7 = random_limits(rng, 7);
    qd7[trial % 7] = 1e-9;
    const Vec3 u = random_unit(rng);
    const Vec3 axis = random_unit(rng);
    for (OmegaConstraint omega : kModes) {
      const VelocityResult res = solver.solve(omega, J7, qd7, u, axis);
      expect_rel_near(res.velocity_mps, brute_force(constraint_rows(omega, J7, qd7, u, axis)),
                      kRelTol, "tiny limit");
      expect_feasible(omega, J7, qd7, u, axis, res);
    }
  }
}

TEST(VelocityDegenerate, RedundantArmsUpToSixteenJoints) {
  std::mt19937 rng(16);
  VelocitySolver solver;
  for (int n : {9, 12, 16}) {
    const Mat6X J = random_chain_jacobian(rng, n);
    const Eigen::VectorXd qd_max = random_limits(rng, n);
    const Vec3 u = random_unit(rng);
    const Vec3 axis = random_unit(rng);
    for (OmegaConstraint omega : kModes) {
      SCOPED_TRACE(::testing::Message() << "n=" << n << " " << to_string(omega));
      const VelocityResult res = solver.solve(omega, J, qd_max, u, axis);
      ASSERT_TRUE(res.ok());
      expect_feasible(omega, J, qd_max, u, axis, res);
      // SLSQP as the reference (vertex enumeration is too large here).
      const double reference = slsqp(constraint_rows(omega, J, qd_max, u, axis));
      if (!std::isnan(reference)) expect_rel_near(res.velocity_mps, reference, kRelTol, "SLSQP");
    }
  }
}

TEST(VelocityEstimates, WorstCaseAndPseudoInverseClosedForms) {
  std::mt19937 rng(3);
  const Mat6X J = random_chain_jacobian(rng, 6);
  const Eigen::VectorXd qd_max = random_limits(rng, 6);
  const Vec3 u = random_unit(rng);
  const VelocityResult worst = worst_case_component(J, qd_max, u);
  const Eigen::VectorXd g = J.topRows<3>().transpose() * u;
  EXPECT_NEAR(worst.velocity_mps, g.cwiseAbs().dot(qd_max), 1e-14);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(worst.joint_velocity[i], g[i] > 0 ? qd_max[i] : -qd_max[i]);
  EXPECT_EQ(worst.num_saturated, 6);

  const VelocityResult pinv = pseudo_inverse(J, qd_max, u);
  const Eigen::VectorXd direction =
      J.topRows<3>().completeOrthogonalDecomposition().pseudoInverse() * u;
  const double scale = (qd_max.array() / direction.array().abs()).minCoeff();
  EXPECT_LE((pinv.joint_velocity - scale * direction).norm(), 1e-12);
  EXPECT_EQ(pinv.num_saturated, 1);
  EXPECT_NEAR(pinv.velocity_mps, u.dot(J.topRows<3>() * pinv.joint_velocity), 1e-14);
}

TEST(VelocityEstimates, PseudoInverseOfRankDeficientJacobian) {
  // J_P,v of rank 1 (all columns along x): J^+ u keeps only the x part of u.
  Mat6X J = Mat6X::Zero(6, 3);
  J.row(0) << 1.0, 2.0, -1.0;
  const Eigen::Vector3d qd_max(1.0, 1.0, 1.0);
  const Vec3 u = Vec3(1.0, 1.0, 0.0).normalized();
  const VelocityResult pinv = pseudo_inverse(J, qd_max, u);
  ASSERT_TRUE(pinv.ok());
  // J^+ u is parallel to (1, 2, -1); joint 2 saturates: qd = (0.5, 1, -0.5), v_x = 3.
  EXPECT_NEAR(pinv.joint_velocity[1], 1.0, 1e-12);
  EXPECT_NEAR(pinv.velocity_mps, 3.0 / std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(pinv.off_axis_mps, 3.0 / std::sqrt(2.0), 1e-12);  // (3,0,0) - 1.5 (1,1,0)
  // The exact LP knows that P cannot move along u at all.
  EXPECT_EQ(max_velocity(OmegaConstraint::kFree, J, qd_max, u).status,
            VelocityStatus::kUnreachable);
}

// Against Eigen's complete orthogonal decomposition for every rank of J_P,v (0 to 3) and n from
// 1 to 8; direction agreement to 1e-10 relative (the scaled motions are compared).
TEST(VelocityEstimates, PseudoInverseMatchesEigenForEveryRank) {
  std::mt19937 rng(12);
  for (int trial = 0; trial < 200; ++trial) {
    const int n = 1 + trial % 8;
    const int rank = std::min(n, trial % 4);
    Mat6X J = Mat6X::Zero(6, n);
    if (rank > 0) {
      std::normal_distribution<double> normal(0.0, 1.0);
      MatX left(3, rank), right(rank, n);
      for (Eigen::Index i = 0; i < left.size(); ++i) left.data()[i] = normal(rng);
      for (Eigen::Index i = 0; i < right.size(); ++i) right.data()[i] = normal(rng);
      J.topRows<3>() = left * right;
    }
    const Eigen::VectorXd qd_max = random_limits(rng, n);
    const Vec3 u = random_unit(rng);
    SCOPED_TRACE(::testing::Message() << "trial=" << trial << " n=" << n << " rank=" << rank);
    const VelocityResult pinv = pseudo_inverse(J, qd_max, u);
    Eigen::CompleteOrthogonalDecomposition<MatX> cod(MatX(J.topRows<3>()));
    cod.setThreshold(1e-10);
    const Eigen::VectorXd direction = cod.pseudoInverse() * u;
    if (direction.norm() < 1e-12) {
      EXPECT_EQ(pinv.status, VelocityStatus::kUnreachable);
      continue;
    }
    const double scale = (qd_max.array() / direction.array().abs()).minCoeff();
    EXPECT_LE((pinv.joint_velocity - scale * direction).norm(), 1e-10 * scale * direction.norm());
    const Vec3 v_P = J.topRows<3>() * pinv.joint_velocity;
    EXPECT_NEAR(pinv.velocity_mps, u.dot(v_P), 1e-12);
    EXPECT_NEAR(pinv.off_axis_mps, (v_P - u.dot(v_P) * u).norm(), 1e-12);
  }
}

// Scaling J by sj and qd_max by sq scales every speed by sj * sq and keeps every status, across
// the range the model admits (lengths up to 1e3 m, joint limits 1e-9 to 1e6): this guards the
// closed forms' fraction-free elimination, whose entries grow like minors of J diag(qd_max).
TEST(VelocityLp, ScaleInvariantOverTheModelsRange) {
  std::mt19937 rng(9);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int n : {3, 6, 7, 9}) {
    for (int trial = 0; trial < 60; ++trial) {
      Mat6X J(6, n);
      for (Eigen::Index i = 0; i < J.size(); ++i) J.data()[i] = normal(rng);
      Eigen::VectorXd qd_max(n);
      for (int i = 0; i < n; ++i) qd_max[i] = 0.5 + std::abs(normal(rng));
      const Vec3 u = Vec3(normal(rng), normal(rng), normal(rng)).normalized();
      const Vec3 axis = Vec3(normal(rng), normal(rng), normal(rng)).normalized();
      for (const OmegaConstraint omega :
           {OmegaConstraint::kZero, OmegaConstraint::kFree, OmegaConstraint::kAxis}) {
        const VelocityResult base = max_velocity(omega, J, qd_max, u, axis);
        ASSERT_TRUE(base.status == VelocityStatus::kOptimal ||
                    base.status == VelocityStatus::kUnreachable);
        for (const double sj : {1e-8, 1e8}) {
          for (const double sq : {1e-9, 1e6}) {
            const VelocityResult r = max_velocity(omega, J * sj, qd_max * sq, u, axis);
            ASSERT_EQ(r.status, base.status) << to_string(omega) << " n " << n << " sj " << sj
                                             << " sq " << sq << " " << r.message;
            EXPECT_NEAR(r.velocity_mps / (sj * sq), base.velocity_mps, 1e-9 * base.velocity_mps)
                << to_string(omega) << " n " << n << " sj " << sj << " sq " << sq;
          }
        }
      }
    }
  }
}

TEST(VelocityLp, AcceptsNearlyUnitDirections) {
  const Mat6X J = planar_2r();
  const Eigen::Vector2d qd_max(1.0, 2.0);
  const VelocityResult r =
      max_velocity(OmegaConstraint::kFree, J, qd_max, Vec3(1.0 + 5e-7, 0.0, 0.0));
  EXPECT_NEAR(r.velocity_mps, 0.6, 1e-14);

  // Between the one-pass check (| |u|^2 - 1 | <= 1e-6) and the detailed one (| |u| - 1 | <=
  // 1e-6): accepted through the detailed check, on every entry point; just beyond: rejected.
  const Vec3 edge(1.0 + 9e-7, 0.0, 0.0), beyond(1.0 + 1.1e-6, 0.0, 0.0);
  for (const OmegaConstraint omega :
       {OmegaConstraint::kZero, OmegaConstraint::kFree, OmegaConstraint::kAxis}) {
    const VelocityResult at_edge =
        max_velocity(omega, J, qd_max, edge, Vec3(0.0, 0.0, 1.0) * (1.0 - 9e-7));
    EXPECT_NE(at_edge.status, VelocityStatus::kInvalidInput) << to_string(omega) << at_edge.message;
    EXPECT_THAT(max_velocity(omega, J, qd_max, beyond).message,
                AllOf(HasSubstr("u = (1.00000"), HasSubstr(", 0, 0) is not a unit vector")));
  }
  EXPECT_NEAR(max_velocity(OmegaConstraint::kFree, J, qd_max, edge).velocity_mps, 0.6, 1e-14);
  EXPECT_THAT(
      max_velocity(OmegaConstraint::kAxis, J, qd_max, edge, Vec3(0.0, 0.0, 1.0 + 1.1e-6)).message,
      AllOf(HasSubstr("axis = (0, 0, 1.00000"), HasSubstr(") is not a unit vector")));
  const VelocityModes modes = max_velocity_all_modes(J, qd_max, edge, Vec3(0.0, 0.0, 1.0 + 9e-7));
  EXPECT_NEAR(modes.omega_free.velocity_mps, 0.6, 1e-14);
  EXPECT_NE(modes.omega_axis->status, VelocityStatus::kInvalidInput) << modes.omega_axis->message;
}

// ---- invalid input ------------------------------------------------------------------------

TEST(VelocityInput, MessagesNameTheFieldAndValue) {
  const Mat6X J = planar_2r();
  const Eigen::Vector2d qd_max(1.0, 2.0);
  const Vec3 u = Vec3::UnitX();
  auto message = [](const VelocityResult& r) {
    EXPECT_EQ(r.status, VelocityStatus::kInvalidInput);
    return r.message;
  };
  EXPECT_THAT(message(max_velocity(OmegaConstraint::kFree, Mat6X(6, 0), Eigen::VectorXd(0), u)),
              HasSubstr("J_P has 0 columns; need 1 to 32 joints"));
  EXPECT_THAT(message(max_velocity(OmegaConstraint::kFree, Mat6X::Zero(6, 33),
                                   Eigen::VectorXd::Ones(33), u)),
              HasSubstr("J_P has 33 columns"));
  EXPECT_THAT(message(max_velocity(OmegaConstraint::kFree, J, Eigen::Vector3d(1, 1, 1), u)),
              HasSubstr("qd_max has 3 entries but J_P has 2 columns"));
  Mat6X J_nan = J;
  J_nan(2, 1) = std::nan("");
  EXPECT_THAT(message(max_velocity(OmegaConstraint::kZero, J_nan, qd_max, u)),
              HasSubstr("J_P(2, 1) = nan is not finite"));
  Mat6X J_inf = J;
  J_inf(4, 0) = -std::numeric_limits<double>::infinity();
  EXPECT_THAT(message(worst_case_component(J_inf, qd_max, u)),
              HasSubstr("J_P(4, 0) = -inf is not finite"));

  const Mat6X J4 = Mat6X::Ones(6, 4);
  EXPECT_THAT(message(max_velocity(OmegaConstraint::kFree, J4, Eigen::Vector4d(1, 1, 1, -1), u)),
              HasSubstr("qd_max[3] = -1 must be positive and finite"));
  EXPECT_THAT(message(pseudo_inverse(J, Eigen::Vector2d(0.0, 1.0), u)),
              HasSubstr("qd_max[0] = 0 must be positive and finite"));
  EXPECT_THAT(
      message(max_velocity(OmegaConstraint::kFree, J,
                           Eigen::Vector2d(1.0, std::numeric_limits<double>::infinity()), u)),
      HasSubstr("qd_max[1] = inf must be positive and finite"));
  EXPECT_THAT(
      message(max_velocity(OmegaConstraint::kFree, J, Eigen::Vector2d(std::nan(""), 1.0), u)),
      HasSubstr("qd_max[0] = nan must be positive and finite"));

  EXPECT_THAT(message(max_velocity(OmegaConstraint::kFree, J, qd_max, Vec3::Zero())),
              HasSubstr("u = (0, 0, 0) is not a unit vector"));
  EXPECT_THAT(message(max_velocity(OmegaConstraint::kFree, J, qd_max, Vec3(1.0, 1.0, 0.0))),
              HasSubstr("u = (1, 1, 0) is not a unit vector"));
  EXPECT_THAT(message(max_velocity(OmegaConstraint::kFree, J, qd_max, Vec3(std::nan(""), 0, 0))),
              HasSubstr("u = (nan, 0, 0) is not a unit vector"));
  EXPECT_THAT(message(max_velocity(OmegaConstraint::kAxis, J, qd_max, u, Vec3(0.0, 0.0, 2.0))),
              HasSubstr("axis = (0, 0, 2) is not a unit vector"));
  // The axis is ignored (not checked) by the other modes.
  EXPECT_TRUE(max_velocity(OmegaConstraint::kFree, J, qd_max, u, Vec3::Zero()).ok());

  const VelocityModes modes = max_velocity_all_modes(J, qd_max, u, Vec3::Zero());
  for (const VelocityResult* r : {&modes.omega_zero, &modes.omega_free, &*modes.omega_axis,
                                  &modes.pseudo_inverse, &modes.worst_case_component}) {
    EXPECT_THAT(message(*r), HasSubstr("axis = (0, 0, 0) is not a unit vector"));
  }

  const VelocityResult tip = max_velocity(OmegaConstraint::kFree, J, qd_max, u);
  EXPECT_THAT(message(lever_arm(Mat6X::Zero(6, 3), tip, u)),
              HasSubstr("tip_optimum.joint_velocity has 2 entries but J_P has 3 columns"));
  EXPECT_THAT(message(lever_arm(J, tip, Vec3(0.0, 0.5, 0.0))),
              HasSubstr("u = (0, 0.5, 0) is not a unit vector"));
  EXPECT_THAT(message(lever_arm(J, modes.omega_free, u)),
              HasSubstr("tip_optimum has status 'invalid input': axis = (0, 0, 0)"));
  EXPECT_THAT(message(lever_arm(J_nan, tip, u)), HasSubstr("J_P(2, 1) = nan is not finite"));
}

// ---- closed forms against the simplex -----------------------------------------------------

// omega_zero and omega_axis with six or seven joints and omega_free with a rank-3 J_P,v have
// closed forms; the solver with them off runs the simplex on the same problem. Same velocity to
// 1e-10 relative, both feasible, and the closed forms are taken on well-conditioned problems
// (iterations == 0).
TEST(VelocityClosedForms, AgreeWithTheSimplex) {
  std::mt19937 rng(4242);
  VelocitySolver closed, simplex;
  simplex.use_closed_forms(false);
  int closed_zero = 0, closed_free = 0, closed_axis = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const int n = 3 + trial % 10;  // 3..12
    const Mat6X J = random_chain_jacobian(rng, n);
    const Eigen::VectorXd qd_max = random_limits(rng, n);
    const Vec3 u = random_unit(rng);
    const Vec3 axis = random_unit(rng);
    for (OmegaConstraint omega : kModes) {
      SCOPED_TRACE(::testing::Message()
                   << "trial=" << trial << " n=" << n << " " << to_string(omega));
      const VelocityResult a = closed.solve(omega, J, qd_max, u, axis);
      const VelocityResult b = simplex.solve(omega, J, qd_max, u, axis);
      ASSERT_EQ(a.status, b.status) << a.message << b.message;
      expect_rel_near(a.velocity_mps, b.velocity_mps, 1e-10, "v");
      expect_feasible(omega, J, qd_max, u, axis, a);
      if (a.iterations == 0 && b.iterations > 0) {
        (omega == OmegaConstraint::kZero   ? closed_zero
         : omega == OmegaConstraint::kFree ? closed_free
                                           : closed_axis)++;
      }
    }
  }
  EXPECT_GT(closed_zero, 30);   // of 80 six- and seven-joint cases
  EXPECT_GT(closed_free, 350);  // of 400
  EXPECT_GT(closed_axis, 60);   // of 80 six- and seven-joint cases
}

// Rank-deficient and tied problems leave the closed forms for the simplex: the integer
// Jacobians above, here compared path against path.
TEST(VelocityClosedForms, DegenerateProblemsFallBackToTheSimplex) {
  std::mt19937 rng(99);
  std::uniform_int_distribution<int> entry(-1, 1);
  VelocitySolver closed, simplex;
  simplex.use_closed_forms(false);
  for (int trial = 0; trial < 300; ++trial) {
    const int n = 3 + trial % 5;  // 3..7: six joints every fifth trial
    Mat6X J(6, n);
    for (Eigen::Index i = 0; i < J.size(); ++i) J.data()[i] = entry(rng);
    const Eigen::VectorXd qd_max = Eigen::VectorXd::Ones(n);
    const Vec3 u = trial % 2 ? Vec3::UnitX() : Vec3(1.0, -1.0, 1.0).normalized();
    const Vec3 axis = trial % 3 ? Vec3::UnitZ() : Vec3(1.0, 1.0, 0.0).normalized();
    for (OmegaConstraint omega : kModes) {
      SCOPED_TRACE(::testing::Message() << "trial=" << trial << " " << to_string(omega));
      const VelocityResult a = closed.solve(omega, J, qd_max, u, axis);
      const VelocityResult b = simplex.solve(omega, J, qd_max, u, axis);
      ASSERT_EQ(a.status, b.status);
      EXPECT_NEAR(a.velocity_mps, b.velocity_mps, 1e-10 * std::max(1.0, b.velocity_mps));
      expect_feasible(omega, J, qd_max, u, axis, a);
    }
  }
}

// A spherical wrist: the last three axes meet at one point, so their translational columns at
// any point P are coplanar and three dual lines share a vertex. The closed form resolves that
// tie (its free line through the box) instead of leaving it to the simplex; same optimum.
TEST(VelocityClosedForms, SphericalWristTiesAgreeWithTheSimplex) {
  std::mt19937 rng(515);
  VelocitySolver closed, simplex;
  simplex.use_closed_forms(false);
  int closed_form = 0;
  const int trials = 300;
  for (int trial = 0; trial < trials; ++trial) {
    const int n = 6 + trial % 2;  // 6 or 7 joints, the last three a spherical wrist
    Mat6X J = random_chain_jacobian(rng, n);
    // Wrist centre to P; every third trial P is the wrist centre (zero wrist columns).
    const Vec3 r_CP = trial % 3 == 0 ? Vec3::Zero() : Vec3(0.2 * random_unit(rng));
    for (int k = n - 3; k < n; ++k) {
      const Vec3 z = random_unit(rng);
      J.col(k) << z.cross(r_CP), z;
    }
    const Eigen::VectorXd qd_max = random_limits(rng, n);
    const Vec3 u = random_unit(rng);
    SCOPED_TRACE(::testing::Message() << "trial=" << trial << " n=" << n);
    const VelocityResult a = closed.omega_free(J, qd_max, u);
    const VelocityResult b = simplex.omega_free(J, qd_max, u);
    ASSERT_EQ(a.status, b.status);
    expect_rel_near(a.velocity_mps, b.velocity_mps, 1e-10, "v");
    expect_feasible(OmegaConstraint::kFree, J, qd_max, u, Vec3::UnitZ(), a);
    if (a.iterations == 0) ++closed_form;
  }
  EXPECT_GT(closed_form, trials * 9 / 10);
}

// omega_zero with seven joints: the closed form (a two-variable LP in (v, t), solved by its
// pair dual) against the simplex and brute-force vertex enumeration, on random chains and on the
// Panda at random configurations. The closed form must be the path taken (iterations == 0) on
// well-conditioned problems and return a vertex (at least two saturated joints).
TEST(VelocityClosedForms, OmegaZeroSevenJoints) {
  std::mt19937 rng(7007);
  VelocitySolver closed, simplex;
  simplex.use_closed_forms(false);
  int closed_form = 0;
  const int trials = 300;
  for (int trial = 0; trial < trials; ++trial) {
    const Mat6X J = random_chain_jacobian(rng, 7);
    const Eigen::VectorXd qd_max = random_limits(rng, 7);
    const Vec3 u = random_unit(rng);
    SCOPED_TRACE(::testing::Message() << "trial=" << trial);
    const VelocityResult a = closed.omega_zero(J, qd_max, u);
    const VelocityResult b = simplex.omega_zero(J, qd_max, u);
    ASSERT_EQ(a.status, b.status) << a.message << b.message;
    expect_rel_near(a.velocity_mps, b.velocity_mps, 1e-10, "closed vs simplex");
    if (trial % 3 == 0) {
      const double expected =
          brute_force(constraint_rows(OmegaConstraint::kZero, J, qd_max, u, Vec3::UnitZ()));
      expect_rel_near(a.velocity_mps, expected, kRelTol, "closed vs brute force");
    }
    expect_feasible(OmegaConstraint::kZero, J, qd_max, u, Vec3::UnitZ(), a);
    if (a.iterations == 0) {
      ++closed_form;
      EXPECT_GE(a.num_saturated, 2);
    }
  }
  EXPECT_GT(closed_form, trials * 9 / 10);

  const Model& panda = testing::shipped_model("panda");
  ASSERT_EQ(panda.dof(), 7);
  Workspace ws(panda);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const Vec3 axes[] = {Vec3::UnitX(),  -Vec3::UnitX(), Vec3::UnitY(),
                       -Vec3::UnitY(), Vec3::UnitZ(),  -Vec3::UnitZ()};
  int panda_closed = 0, panda_cases = 0;
  for (int k = 0; k < 100; ++k) {
    VecX q(7);
    for (int i = 0; i < 7; ++i) {
      q[i] = panda.dof_at(i).lower + unit(rng) * (panda.dof_at(i).upper - panda.dof_at(i).lower);
    }
    forward_kinematics(panda, ws, q);
    tip_jacobian(panda, ws);
    for (const Vec3& u : axes) {
      SCOPED_TRACE(::testing::Message() << "panda k=" << k);
      const VelocityResult a = closed.omega_zero(ws.J_WE, panda.velocity_limits(), u);
      const VelocityResult b = simplex.omega_zero(ws.J_WE, panda.velocity_limits(), u);
      ASSERT_EQ(a.status, b.status);
      expect_rel_near(a.velocity_mps, b.velocity_mps, 1e-10, "panda closed vs simplex");
      expect_feasible(OmegaConstraint::kZero, ws.J_WE, panda.velocity_limits(), u, Vec3::UnitZ(),
                      a);
      panda_closed += a.iterations == 0;
      ++panda_cases;
    }
  }
  EXPECT_GT(panda_closed, panda_cases * 9 / 10);
}

// One problem on both paths: the same status, speeds to 1e-10 relative, the closed form's motion
// feasible. `a` receives the closed form's result.
void expect_paths_agree(VelocitySolver& closed, VelocitySolver& simplex, OmegaConstraint omega,
                        const Mat6X& J, const Eigen::VectorXd& qd_max, const Vec3& u,
                        const Vec3& axis, VelocityResult& a) {
  a = closed.solve(omega, J, qd_max, u, axis);
  const VelocityResult b = simplex.solve(omega, J, qd_max, u, axis);
  ASSERT_EQ(a.status, b.status) << a.message << b.message;
  expect_rel_near(a.velocity_mps, b.velocity_mps, 1e-10, "closed vs simplex");
  expect_feasible(omega, J, qd_max, u, axis, a);
}

// omega_axis with six and seven joints: the closed forms (rows J_P,v, e1^T J_w, e2^T J_w leave
// x = v y + t b for six joints, the two-variable LP of omega_zero with seven, and x = v y +
// t_1 b1 + t_2 b2 for seven, a three-joint dual vertex) against the simplex and brute-force
// vertex enumeration, on random chains with random axes and on the PUMA 560 (six) and the Panda
// (seven) at random configurations, axis z or random. The closed form must be the path taken on
// more than 90 % of the random chains and of the shipped robots' problems (the PUMA's
// wrist-partitioned ties included) and return a vertex: at least n - 4 saturated joints.
TEST(VelocityClosedForms, OmegaAxisSixAndSevenJoints) {
  std::mt19937 rng(6006);
  VelocitySolver closed, simplex;
  simplex.use_closed_forms(false);
  const int trials = 300;
  for (int n : {6, 7}) {
    int closed_form = 0;
    for (int trial = 0; trial < trials; ++trial) {
      const Mat6X J = random_chain_jacobian(rng, n);
      const Eigen::VectorXd qd_max = random_limits(rng, n);
      const Vec3 u = random_unit(rng);
      const Vec3 axis = random_unit(rng);
      SCOPED_TRACE(::testing::Message() << "n=" << n << " trial=" << trial);
      VelocityResult a;
      ASSERT_NO_FATAL_FAILURE(
          expect_paths_agree(closed, simplex, OmegaConstraint::kAxis, J, qd_max, u, axis, a));
      if (trial % 3 == 0) {
        const double expected =
            brute_force(constraint_rows(OmegaConstraint::kAxis, J, qd_max, u, axis));
        expect_rel_near(a.velocity_mps, expected, kRelTol, "closed vs brute force");
      }
      if (a.iterations == 0) {
        ++closed_form;
        EXPECT_GE(a.num_saturated, n - 4);
      }
    }
    EXPECT_GT(closed_form, trials * 9 / 10) << "n=" << n;
  }

  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const Vec3 directions[] = {Vec3::UnitX(),  -Vec3::UnitX(), Vec3::UnitY(),
                             -Vec3::UnitY(), Vec3::UnitZ(),  -Vec3::UnitZ()};
  for (const char* name : {"puma560", "panda"}) {
    const Model& robot = testing::shipped_model(name);
    const int n = robot.dof();
    const Eigen::VectorXd qd_max = robot.velocity_limits();
    Workspace ws(robot);
    int robot_closed = 0, robot_cases = 0;
    for (int k = 0; k < 100; ++k) {
      VecX q(n);
      for (int i = 0; i < n; ++i) {
        q[i] = robot.dof_at(i).lower + unit(rng) * (robot.dof_at(i).upper - robot.dof_at(i).lower);
      }
      forward_kinematics(robot, ws, q);
      tip_jacobian(robot, ws);
      const Vec3 axis = k % 2 ? Vec3::UnitZ() : random_unit(rng);
      for (const Vec3& u : directions) {
        SCOPED_TRACE(::testing::Message() << name << " k=" << k);
        VelocityResult a;
        ASSERT_NO_FATAL_FAILURE(expect_paths_agree(closed, simplex, OmegaConstraint::kAxis, ws.J_WE,
                                                   qd_max, u, axis, a));
        robot_closed += a.iterations == 0;
        ++robot_cases;
      }
    }
    EXPECT_GT(robot_closed, robot_cases * 9 / 10) << name;
  }
}

// Near-singular Jacobians (n = 6 and 7): the angular z row is a combination of the other rows
// plus eps times noise, so the six rows have rank 5 up to eps. The closed form either declines
// (a pivot at most 1e-8 of the largest, or a speed below 1e-6 of the speed scale) or agrees
// with the simplex (and, while eps >= 1e-4, with brute force). Near a singularity the optimum
// itself moves by about 1e-15 / eps under round-off (measured for all three methods), so the
// tolerance is 1e-10 + 1e-14 / eps relative.
TEST(VelocityClosedForms, OmegaZeroNearSingular) {
  std::mt19937 rng(606);
  std::normal_distribution<double> normal(0.0, 1.0);
  VelocitySolver closed, simplex;
  simplex.use_closed_forms(false);
  int taken = 0, declined = 0;
  for (double eps : {1e-2, 1e-4, 1e-6, 1e-7, 1e-8, 1e-9, 1e-11, 1e-14, 0.0}) {
    for (int trial = 0; trial < 24; ++trial) {
      const int n = 6 + trial % 2;
      Mat6X J = random_chain_jacobian(rng, n);
      Eigen::Matrix<double, 1, Eigen::Dynamic> row = Eigen::RowVectorXd::Zero(n);
      for (int r = 0; r < 5; ++r) row += normal(rng) * J.row(r);
      for (int j = 0; j < n; ++j) row[j] += eps * normal(rng);
      J.row(5) = row;
      const Eigen::VectorXd qd_max = random_limits(rng, n);
      const Vec3 u = random_unit(rng);
      SCOPED_TRACE(::testing::Message() << "eps=" << eps << " trial=" << trial << " n=" << n);
      const VelocityResult a = closed.omega_zero(J, qd_max, u);
      const VelocityResult b = simplex.omega_zero(J, qd_max, u);
      ASSERT_NE(a.status, VelocityStatus::kNumericalFailure);
      const double tol = 1e-10 + (eps > 0.0 ? 1e-14 / eps : 0.0);
      const double expected =
          eps >= 1e-4
              ? brute_force(constraint_rows(OmegaConstraint::kZero, J, qd_max, u, Vec3::UnitZ()))
              : 0.0;
      // Both paths report the same status; a path that declined ran the same simplex.
      ASSERT_EQ(a.status, b.status);
      expect_rel_near(a.velocity_mps, b.velocity_mps, tol, "closed vs simplex");
      // Brute force has its own round-off; it is a reference only while the rows are clearly
      // independent (below, the speeds fall to the unreachable threshold of 1e-12 v_scale).
      if (eps >= 1e-4) {
        expect_rel_near(a.velocity_mps, expected, kRelTol, "closed vs brute force");
      }
      if (a.iterations > 0) {
        ++declined;
        EXPECT_EQ(a.velocity_mps, b.velocity_mps);
      } else if (b.iterations > 0) {
        ++taken;
      }
      if (eps == 0.0) {  // the dependent row forces (c . u) v = 0
        EXPECT_EQ(a.status, VelocityStatus::kUnreachable);
      }
      expect_feasible(OmegaConstraint::kZero, J, qd_max, u, Vec3::UnitZ(), a);
    }
  }
  RecordProperty("closed_form_taken", taken);
  RecordProperty("closed_form_declined", declined);
  EXPECT_GT(taken, 40);     // eps >= 1e-6 or so
  EXPECT_GT(declined, 60);  // eps <= 1e-8
}

// Seven joints with one limit of 1e-9 and with two identical columns (so the null motion moves
// only those two joints and the optimum is an edge of the (v, t) polygon, a tie in the dual):
// closed form on and off agree with brute force.
TEST(VelocityClosedForms, OmegaZeroSevenJointsTinyLimitsAndTies) {
  std::mt19937 rng(77);
  VelocitySolver closed, simplex;
  simplex.use_closed_forms(false);
  for (int trial = 0; trial < 60; ++trial) {
    Mat6X J = random_chain_jacobian(rng, 7);
    Eigen::VectorXd qd_max = random_limits(rng, 7);
    if (trial % 2 == 0) {
      qd_max[trial % 7] = 1e-9;
    } else {
      J.col(6) = J.col(trial % 6);
    }
    const Vec3 u = random_unit(rng);
    SCOPED_TRACE(::testing::Message() << "trial=" << trial);
    const VelocityResult a = closed.omega_zero(J, qd_max, u);
    const VelocityResult b = simplex.omega_zero(J, qd_max, u);
    const double expected =
        brute_force(constraint_rows(OmegaConstraint::kZero, J, qd_max, u, Vec3::UnitZ()));
    ASSERT_EQ(a.status, b.status);
    expect_rel_near(a.velocity_mps, expected, kRelTol, "closed vs brute force");
    expect_rel_near(b.velocity_mps, expected, kRelTol, "simplex vs brute force");
    expect_feasible(OmegaConstraint::kZero, J, qd_max, u, Vec3::UnitZ(), a);
  }
}

// Three coplanar columns whose dual lines meet at the optimal vertex: only joint 0 moves P
// along z, so v = 0.1 sqrt(2) with joint 0 saturated and joints 1-3 on a line of solutions.
TEST(VelocityClosedForms, ThreeLinesThroughTheOptimalVertex) {
  Mat6X J = Mat6X::Zero(6, 4);
  J.col(0).head<3>() = Vec3(1.0, 0.0, 0.1);
  J.col(1).head<3>() = Vec3(1.0, 0.0, 0.0);
  J.col(2).head<3>() = Vec3(0.0, 1.0, 0.0);
  J.col(3).head<3>() = Vec3(1.0, 1.0, 0.0).normalized();
  const Eigen::VectorXd qd_max = Eigen::VectorXd::Ones(4);
  const Vec3 u = Vec3(1.0, 0.0, 1.0).normalized();
  VelocitySolver solver;
  const VelocityResult result = solver.omega_free(J, qd_max, u);
  ASSERT_EQ(result.status, VelocityStatus::kOptimal);
  EXPECT_EQ(result.iterations, 0);  // the closed form resolved the tie
  expect_rel_near(result.velocity_mps, 0.1 * std::sqrt(2.0), 1e-12, "v");
  expect_feasible(OmegaConstraint::kFree, J, qd_max, u, Vec3::UnitZ(), result);
  EXPECT_THAT(result.saturated(), ::testing::Contains(0));
}

}  // namespace
}  // namespace safetymap
