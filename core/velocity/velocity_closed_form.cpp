// The closed forms of the velocity linear programs (docs/velocity.md, "Closed forms"): omega_zero
// with six or seven joints, omega_axis with six or seven, omega_free with a rank-3 J_P,v.
#include <algorithm>
#include <array>
#include <cmath>

#include "core/common/simd.hpp"
#include "core/velocity/velocity_internal.hpp"

namespace safetymap::detail {
namespace {

constexpr double kPivotTol = 1e-8;        // eliminate: smallest pivot / largest
constexpr double kGramRankTol = 1e-15;    // omega_free: det(A A^T) / (tr / 3)^3
constexpr double kDegenerateTol = 1e-9;   // omega_free: |a_k . lambda| / (|a_k| |lambda|) ties
constexpr double kPrimalTol = 1e-9;       // closed forms: recovered |x| and residual slack
constexpr int kDualVertexMaxDof = 12;     // beyond this the simplex is cheaper
constexpr double kNullRoundOff = 1e-12;   // pair / triple duals: b entries or minors below this
                                          // fraction of the largest are zero
constexpr double kClosedMinSpeed = 1e-6;  // omega_zero, omega_axis: v / v_scale below this: the
                                          // simplex decides (near-unreachable, round-off)

template <int M, int N>
constexpr int kNullVectors = N > M ? N - M : 1;  // rows of b (one unused row when N = M)

// Elimination with column pivoting on the M x N constraint matrix A (the columns are the
// joints, scaled by their limits: omega_zero A = J diag(qd_max), M = 6; omega_axis the rows
// J_P,v, e1^T J_w, e2^T J_w, M = 5) for A x = e (e = [u; 0]); N = M, M + 1 or M + 2. Row c takes
// as pivot its largest entry among the joints not yet pivoted, so the joints left over are the
// ones the others determine best. Gives a particular solution y (A y = e, the left-over joints
// at 0) and for N > M the null vectors b_l (A b_l = 0, 1 at left-over joint l, 0 at the others).
// False when a pivot is at most kPivotTol times the largest (rank below M up to round-off): the
// simplex decides then. fill(T) writes A into the local T, stored as six rows: rows M..5 are
// zero (never pivoted, their updates stay zero), so every column op is on packed 6-vectors.
//
// Latency-bound, so: no division in the pivot chain (fraction-free steps with the previous
// pivot's reciprocal as scale: rows r > c become (pi_c row_r - A(r, p) row_c) / pi_{c-1}, a
// multiple of the usual eliminated row, so the pivot choice and the solution are the usual ones,
// and row c's pivot pi_c is the usual pivot times pi_{c-1}, which keeps every entry of the size
// of a c x c minor; each reciprocal is ready one step after its pivot), and no row swaps (a
// pivoted joint is masked out of later searches by a +inf penalty). Each step updates the row
// pairs below its pivot for all joints, as packed pairs whose factors are built in registers;
// the extra products only touch entries that are never read again (pivoted joints below their
// pivot row), and every column is read and written as the same aligned pairs, so no load waits
// on a failed store-to-load forward.
template <int M, int N, class Fill>
bool eliminate(const Fill& fill, const Vec3& u, double (&y)[N],
               double (&b)[kNullVectors<M, N>][N]) {
  static_assert(M <= 6 && N >= M && N <= M + 2);
  constexpr int K = kNullVectors<M, N>;
  Eigen::Matrix<double, 6, N> T;
  fill(T);
  Vec6 e = Vec6::Zero();  // not a comma initializer: that is an out-of-line call at -O2
  e.head<3>() = u;
  int joint[M];  // joint[c]: the joint pivoted on row c
  double inv_pivot[M];
  double penalty[N];  // 0 while joint j may still pivot, +inf after: masks it out of the search
  SM_UNROLL
  for (int j = 0; j < N; ++j) penalty[j] = 0.0;
  double largest = 0.0, smallest = kInf, inv_previous = 1.0;
  SM_UNROLL
  for (int c = 0; c < M; ++c) {
    // The largest |A(c, j)| over the joints not yet pivoted (row c carries one scale, so the
    // choice is the usual elimination's). The compiler makes this a chain of predicted
    // branches, which measured faster than a balanced tree of selections or branch-free code
    // (bit masks, cmov): the load of the pivot column then starts on the predicted pivot.
    int p = 0;
    double best = -kInf;
    SM_UNROLL
    for (int j = 0; j < N; ++j) {
      const double a = std::abs(T(c, j)) - penalty[j];
      p = a > best ? j : p;
      best = std::max(best, a);
    }
    penalty[p] = kInf;
    joint[c] = p;
    const double pi = T(c, p);
    const double size = best * std::abs(inv_previous);  // the usual pivot's size
    largest = std::max(largest, size);
    smallest = std::min(smallest, size);
    // Rows r > c: row_r = (pi row_r - A(r, p) row_c) / pi_{c-1}; rows r <= c unchanged. Only
    // the row pairs holding rows c + 1 .. M - 1 change (none after the last pivot); the pair
    // split by c gets scale 1 and multiplier 0 in its upper row. Each pair's factors are built
    // in registers (a scalar store into a vector read back as a pair stalls the forwarding).
    const double scale = pi * inv_previous;
    SM_UNROLL
    for (int k = 0; k < 3; ++k) {
      if (2 * k + 1 <= c || c + 1 == M) continue;  // constants once unrolled
      const bool split = 2 * k == c;
      const DoublePair p_k = load_pair(&T(2 * k, p)) * inv_previous;
      const DoublePair scale_k = {split ? 1.0 : scale, scale};
      const DoublePair f_k = {split ? 0.0 : p_k[0], p_k[1]};
      SM_UNROLL
      for (int j = 0; j < N; ++j) {
        store_pair(&T(2 * k, j), scale_k * load_pair(&T(2 * k, j)) - f_k * T(c, j));
      }
      store_pair(&e[2 * k], scale_k * load_pair(&e[2 * k]) - f_k * e[c]);
    }
    inv_previous = 1.0 / pi;
    inv_pivot[c] = inv_previous;
  }
  if (!(smallest > kPivotTol * largest)) return false;  // also false for NaN
  // Back substitution, U(r, c) = T(r, joint[c]): U y = e and, for N > M, U b_l = -(left-over
  // joint l's column).
  int left_over[K] = {};  // the joints never pivoted, ascending (N > M: exactly K of them)
  int found = 0;
  SM_UNROLL
  for (int j = 0; j < N; ++j) {
    if (penalty[j] == 0.0) left_over[found++] = j;
  }
  double yp[M], bp[K][M];
  SM_UNROLL
  for (int r = M - 1; r >= 0; --r) {
    double vy = e[r], vb[K];
    SM_UNROLL
    for (int l = 0; l < K; ++l) vb[l] = N > M ? -T(r, left_over[l]) : 0.0;
    SM_UNROLL
    for (int c = r + 1; c < M; ++c) {
      const double U_rc = T(r, joint[c]);
      vy -= U_rc * yp[c];
      SM_UNROLL
      for (int l = 0; l < K; ++l) vb[l] -= U_rc * bp[l][c];
    }
    yp[r] = vy * inv_pivot[r];
    SM_UNROLL
    for (int l = 0; l < K; ++l) bp[l][r] = vb[l] * inv_pivot[r];
  }
  // Overflow or NaN anywhere (the pivot tests above compare sizes only): the simplex decides.
  double poison = 0.0;
  SM_UNROLL
  for (int r = 0; r < M; ++r) {
    poison += yp[r] * 0.0;
    SM_UNROLL
    for (int l = 0; l < K; ++l) poison += bp[l][r] * 0.0;
  }
  if (poison != 0.0) return false;
  SM_UNROLL
  for (int c = 0; c < M; ++c) {
    y[joint[c]] = yp[c];
    SM_UNROLL
    for (int l = 0; l < K; ++l) b[l][joint[c]] = bp[l][c];
  }
  if constexpr (N > M) {
    SM_UNROLL
    for (int l = 0; l < K; ++l) {
      y[left_over[l]] = 0.0;
      SM_UNROLL
      for (int m = 0; m < K; ++m) b[l][left_over[m]] = l == m ? 1.0 : 0.0;
    }
  }
  return true;
}

// Fills A = J diag(qd_max): joint j's column scaled by its limit.
template <int N>
auto scaled_columns(const Eigen::Ref<const Mat6X>& J_WP, const Eigen::Ref<const VecX>& qd_max) {
  return [&](Eigen::Matrix<double, 6, N>& A) {
    SM_UNROLL
    for (int j = 0; j < N; ++j) A.col(j) = J_WP.col(j) * qd_max[j];
  };
}

// The smallest ratio num / den of many candidates, compared without divisions, in G
// independent running minima (candidate t goes to lane t mod G, so the lanes' dependent
// compare-and-select chains are of equal length and overlap). Starts at +inf (1 / 0).
template <int G>
struct RunningMinima {
  double num[G], den[G];
  int index[G];

  RunningMinima() {
    for (int g = 0; g < G; ++g) {
      num[g] = 1.0;
      den[g] = 0.0;
      index[g] = -1;
    }
  }
  void offer(int t, double candidate_num, double candidate_den, int candidate_index) {
    const int g = t % G;
    const bool better = candidate_num * den[g] < num[g] * candidate_den;
    num[g] = better ? candidate_num : num[g];
    den[g] = better ? candidate_den : den[g];
    index[g] = better ? candidate_index : index[g];
  }
  // The smallest of the lanes into lane 0 (the lower lane on a tie).
  void merge() {
    for (int g = 1; g < G; ++g) {
      if (num[g] * den[0] < num[0] * den[g]) {
        num[0] = num[g];
        den[0] = den[g];
        index[0] = index[g];
      }
    }
  }
};

// The LP max v subject to |v y_i + t b_i| <= 1 in (v, t), for x = v y + t b. Its dual,
// min |lambda|_1 subject to sum lambda_i y_i = 1 and sum lambda_i b_i = 0, has an optimal vertex
// on two joints i, j: v = min over i < j of (|b_i| + |b_j|) / |y_i b_j - y_j b_i|. At that pair
// both constraints are tight with the signs of lambda (complementary slackness), which gives
// (v, t); at a tie (an optimal edge) any t of the feasible interval at that v. Returns x (within
// 1e-9 of the box: the caller clamps it) and v, or false when no point is clearly feasible or v
// is below kClosedMinSpeed v_scale: the simplex decides then.
template <int N>
bool best_pair_point(const double (&y)[N], const double (&b_in)[N], double v_scale, double& v,
                     double (&x)[N]) {
  // Entries of b at round-off level (at most kNullRoundOff of its largest, which is >= 1) are
  // zero: a joint the null motion does not move (e.g. a wrist-partitioned arm's first three) must
  // not pair with another such joint (0 / 0 in the ratio). The residual check covers the change.
  double b[N], b_largest = 0.0;
  SM_UNROLL
  for (int k = 0; k < N; ++k) b_largest = std::max(b_largest, std::abs(b_in[k]));
  SM_UNROLL
  for (int k = 0; k < N; ++k) b[k] = std::abs(b_in[k]) <= kNullRoundOff * b_largest ? 0.0 : b_in[k];
  // The best dual pair (index i * N + j).
  RunningMinima<3> best;
  int ordinal = 0;  // a constant once unrolled
  SM_UNROLL
  for (int i = 0; i < N; ++i) {
    SM_UNROLL
    for (int j = i + 1; j < N; ++j) {
      best.offer(ordinal++, std::abs(b[i]) + std::abs(b[j]), std::abs(y[i] * b[j] - y[j] * b[i]),
                 i * N + j);
    }
  }
  best.merge();
  const double best_num = best.num[0], best_den = best.den[0];
  const int best_pair = best.index[0];
  const int best_i = best_pair < 0 ? -1 : best_pair / N;
  const int best_j = best_pair % N;
  if (best_i < 0 || !(best_den > 0.0) || !std::isfinite(best_num)) return false;
  const int i = best_i, j = best_j;
  const double det = y[i] * b[j] - y[j] * b[i];
  // lambda_i = b_j / det, lambda_j = -b_i / det; x_i = sign(lambda_i), x_j = sign(lambda_j).
  const double s_i = b[j] / det >= 0.0 ? 1.0 : -1.0;
  const double s_j = -b[i] / det >= 0.0 ? 1.0 : -1.0;
  v = best_num / best_den;
  const double t = (y[i] * s_j - y[j] * s_i) / det;
  if (!(std::isfinite(v) && v > kClosedMinSpeed * v_scale)) return false;
  bool feasible = true;
  SM_UNROLL
  for (int k = 0; k < N; ++k) {
    x[k] = v * y[k] + t * b[k];
    feasible = feasible && std::abs(x[k]) <= 1.0 + kPrimalTol;
  }
  if (feasible) {
    x[i] = s_i;
    x[j] = s_j;
    return true;
  }
  // A tie: lambda_j = 0 (b_i = 0) or an optimal edge, so the pair's signs do not fix t. At the
  // optimal v every t in the intersection of |v y_k + t b_k| <= 1 is optimal: take its lower end
  // (a vertex: that joint saturates too), or its middle if round-off emptied it.
  double t_lo = -kInf, t_hi = kInf;
  SM_UNROLL
  for (int k = 0; k < N; ++k) {
    if (b[k] == 0.0) continue;
    const double a = (-1.0 - v * y[k]) / b[k], c = (1.0 - v * y[k]) / b[k];
    t_lo = std::max(t_lo, std::min(a, c));
    t_hi = std::min(t_hi, std::max(a, c));
  }
  const double t_edge = t_lo <= t_hi ? t_lo : 0.5 * (t_lo + t_hi);
  if (!std::isfinite(t_edge)) return false;
  feasible = true;
  SM_UNROLL
  for (int k = 0; k < N; ++k) {
    x[k] = v * y[k] + t_edge * b[k];
    feasible = feasible && std::abs(x[k]) <= 1.0 + kPrimalTol;
  }
  return feasible;
}

// omega_zero with six or seven joints and J of rank 6 (docs/velocity.md, "Closed forms").
// Six: J qd = [v u; 0] fixes the direction of x = qd / qd_max: x = v y, v = 1 / max_i |y_i|.
// Seven: x = v y + t b, a two-variable LP (best_pair_point); the point is checked feasible.
bool omega_zero_closed_form(const Eigen::Ref<const Mat6X>& J_WP,
                            const Eigen::Ref<const VecX>& qd_max, const Vec3& u, double v_scale,
                            VelocityResult& result) {
  const int n = static_cast<int>(J_WP.cols());
  if (n == 6) {
    double y[6], b[1][6];
    if (!eliminate<6, 6>(scaled_columns<6>(J_WP, qd_max), u, y, b)) return false;
    double largest = 0.0;
    SM_UNROLL
    for (int i = 0; i < 6; ++i) largest = std::max(largest, std::abs(y[i]));
    if (!std::isfinite(largest) || !(largest > 0.0)) return false;
    const double v = 1.0 / largest;
    if (!(v > kClosedMinSpeed * v_scale)) return false;
    SM_UNROLL
    for (int i = 0; i < 6; ++i) {
      result.joint_velocity[i] = std::clamp(v * y[i], -1.0, 1.0) * qd_max[i];
    }
    finish(J_WP, qd_max, u, v, v_scale, result);
    return true;
  }
  if (n != 7) return false;
  double y[7], b[1][7], x[7], v = 0.0;
  if (!eliminate<6, 7>(scaled_columns<7>(J_WP, qd_max), u, y, b)) return false;
  if (!best_pair_point<7>(y, b[0], v_scale, v, x)) return false;
  // The residual of J qd = [v u; 0] against the speed scale (round-off of the elimination).
  Vec6 residual = Vec6::Zero();
  residual.head<3>() = -v * u;
  SM_UNROLL
  for (int k = 0; k < 7; ++k) {
    x[k] = std::clamp(x[k], -1.0, 1.0);
    residual += J_WP.col(k) * (x[k] * qd_max[k]);
  }
  if (!(residual.norm() <= kPrimalTol * v_scale)) return false;
  SM_UNROLL
  for (int k = 0; k < 7; ++k) result.joint_velocity[k] = x[k] * qd_max[k];
  finish_with_off_axis(qd_max, v, v_scale, residual.head<3>().norm(), result);
  return true;
}

// The LP max v subject to |v y_k + t_1 b1_k + t_2 b2_k| <= 1 in (v, t_1, t_2). Its dual,
// min |lambda|_1 subject to lambda . y = 1, lambda . b1 = lambda . b2 = 0, has an optimal vertex
// on three joints i, j, k: with the 2x2 minors P_pq = b1_p b2_q - b1_q b2_p, lambda = (P_jk,
// -P_ik, P_ij) / det, det = y_i P_jk - y_j P_ik + y_k P_ij, so v = min over the 35 triples of
// (|P_jk| + |P_ik| + |P_ij|) / |det|. Minors at round-off level (kNullRoundOff of the largest)
// are zero. The three box constraints are then tight with the signs of lambda, which gives
// (v, t_1, t_2) by Cramer's rule. Returns x (within 1e-9 of the box: the caller clamps it) and v,
// or false when that point is not clearly feasible (a tie: some lambda_p = 0, or an optimal edge)
// or v is below kClosedMinSpeed v_scale: the simplex decides then.
bool best_triple_point(const double (&y)[7], const double (&b)[2][7], double v_scale, double& v,
                       double (&x)[7]) {
  double P[7][7];
  double P_largest = 0.0;
  SM_UNROLL
  for (int p = 0; p < 7; ++p) {
    SM_UNROLL
    for (int q = p + 1; q < 7; ++q) {
      P[p][q] = b[0][p] * b[1][q] - b[0][q] * b[1][p];
      P_largest = std::max(P_largest, std::abs(P[p][q]));
    }
  }
  SM_UNROLL
  for (int p = 0; p < 7; ++p) {
    SM_UNROLL
    for (int q = p + 1; q < 7; ++q) {
      P[p][q] = std::abs(P[p][q]) <= kNullRoundOff * P_largest ? 0.0 : P[p][q];
    }
  }
  // The best dual triple (index (i * 7 + j) * 7 + k).
  RunningMinima<4> best;
  int ordinal = 0;  // a constant once unrolled
  SM_UNROLL
  for (int i = 0; i < 7; ++i) {
    SM_UNROLL
    for (int j = i + 1; j < 7; ++j) {
      SM_UNROLL
      for (int k = j + 1; k < 7; ++k) {
        best.offer(ordinal++, std::abs(P[j][k]) + std::abs(P[i][k]) + std::abs(P[i][j]),
                   std::abs(y[i] * P[j][k] - y[j] * P[i][k] + y[k] * P[i][j]), (i * 7 + j) * 7 + k);
      }
    }
  }
  best.merge();
  const double best_num = best.num[0], best_den = best.den[0];
  const int best_triple = best.index[0];
  if (best_triple < 0 || !(best_den > 0.0) || !std::isfinite(best_num)) return false;
  const int i = best_triple / 49, j = best_triple / 7 % 7, k = best_triple % 7;
  const double m[3] = {P[j][k], -P[i][k], P[i][j]};
  const double det = y[i] * m[0] + y[j] * m[1] + y[k] * m[2];
  const int tight[3] = {i, j, k};
  double sign[3];
  SM_UNROLL
  for (int p = 0; p < 3; ++p) sign[p] = m[p] / det >= 0.0 ? 1.0 : -1.0;
  v = best_num / best_den;
  if (!(std::isfinite(v) && v > kClosedMinSpeed * v_scale)) return false;
  // Cramer's rule for v y_p + t_1 b1_p + t_2 b2_p = sign_p, p in the triple: t_1 and t_2 replace
  // the b1 and b2 columns by the signs.
  const auto det3 = [&](const double(&c0)[3], const double(&c1)[3], const double(&c2)[3]) {
    return c0[0] * (c1[1] * c2[2] - c1[2] * c2[1]) - c0[1] * (c1[0] * c2[2] - c1[2] * c2[0]) +
           c0[2] * (c1[0] * c2[1] - c1[1] * c2[0]);
  };
  double cy[3], c1[3], c2[3];
  SM_UNROLL
  for (int p = 0; p < 3; ++p) {
    cy[p] = y[tight[p]];
    c1[p] = b[0][tight[p]];
    c2[p] = b[1][tight[p]];
  }
  const double D = det3(cy, c1, c2);
  const double t1 = det3(cy, sign, c2) / D;
  const double t2 = det3(cy, c1, sign) / D;
  bool feasible = std::isfinite(t1) && std::isfinite(t2);
  SM_UNROLL
  for (int q = 0; q < 7; ++q) {
    x[q] = v * y[q] + t1 * b[0][q] + t2 * b[1][q];
    feasible = feasible && std::abs(x[q]) <= 1.0 + kPrimalTol;
  }
  if (!feasible) return false;
  SM_UNROLL
  for (int p = 0; p < 3; ++p) x[tight[p]] = sign[p];
  return true;
}

// omega_axis with six or seven joints and rank-5 constraints: the rows J_P,v, e1^T J_w, e2^T J_w
// (e1, e2 orthonormal, both orthogonal to the axis, as in the simplex) leave x = v y + t b (six
// joints: the two-variable LP of omega_zero with seven, best_pair_point) or x = v y + t_1 b1 +
// t_2 b2 (seven: best_triple_point). The point is checked against both residuals: the linear
// rows to kPrimalTol v_scale, the angular ones to kPrimalTol w_scale.
template <int N>
bool omega_axis_closed_form(const Eigen::Ref<const Mat6X>& J_WP,
                            const Eigen::Ref<const VecX>& qd_max, const Vec3& u, const Vec3& axis,
                            double v_scale, VelocityResult& result) {
  const Vec3 e1 = axis.unitOrthogonal();
  const Vec3 e2 = axis.cross(e1);
  Eigen::Matrix<double, 6, N> A;  // rows: J_P,v, e1^T J_w, e2^T J_w, 0 (scaled by qd_max)
  double w_scale = 0.0;           // sum_j |J_w column j|_1 qd_max_j, the scale of the angular rows
  SM_UNROLL
  for (int j = 0; j < N; ++j) {
    const double q = qd_max[j];
    const Vec3 w = J_WP.col(j).tail<3>() * q;
    // Whole pairs, as the elimination reads them (no scalar stores read back as a pair).
    store_pair(&A(0, j), DoublePair{J_WP(0, j), J_WP(1, j)} * q);
    store_pair(&A(2, j), DoublePair{J_WP(2, j) * q, e1.dot(w)});
    store_pair(&A(4, j), DoublePair{e2.dot(w), 0.0});
    w_scale += std::abs(w[0]) + std::abs(w[1]) + std::abs(w[2]);
  }
  double y[N], b[kNullVectors<5, N>][N], x[N], v = 0.0;
  if (!eliminate<5, N>([&](Eigen::Matrix<double, 6, N>& T) { T = A; }, u, y, b)) return false;
  if constexpr (N == 6) {
    if (!best_pair_point<6>(y, b[0], v_scale, v, x)) return false;
  } else {
    if (!best_triple_point(y, b, v_scale, v, x)) return false;
  }
  Vec6 residual = Vec6::Zero();
  residual.head<3>() = -v * u;
  SM_UNROLL
  for (int k = 0; k < N; ++k) {
    x[k] = std::clamp(x[k], -1.0, 1.0);
    residual += A.col(k) * x[k];
  }
  if (!(residual.head<3>().norm() <= kPrimalTol * v_scale) ||
      !(residual.segment<2>(3).norm() <= kPrimalTol * w_scale)) {
    return false;
  }
  SM_UNROLL
  for (int k = 0; k < N; ++k) result.joint_velocity[k] = x[k] * qd_max[k];
  finish_with_off_axis(qd_max, v, v_scale, residual.head<3>().norm(), result);
  return true;
}

// omega_free when A = J_P,v diag(qd_max) has rank 3, by its dual: v = min sum_k |a_k . lambda|
// over u . lambda = 1. The dual is a convex piecewise-linear function on a plane, coercive for
// rank 3, so its minimum lies where two of the lines a_k . lambda = 0 cross:
// lambda = (a_i x a_j) / (u . (a_i x a_j)). The primal follows by complementary slackness.
bool omega_free_dual_vertices(const Eigen::Ref<const Mat6X>& J_WP,
                              const Eigen::Ref<const VecX>& qd_max, const Vec3& u, double v_scale,
                              VelocityResult& result) {
  const int n = static_cast<int>(J_WP.cols());
  if (n < 3 || n > kDualVertexMaxDof) return false;
  std::array<Vec3, kDualVertexMaxDof> a;
  std::array<double, kDualVertexMaxDof> a_norm;
  Mat3 gram = Mat3::Zero();
  double largest_column = 0.0;
  for (int k = 0; k < n; ++k) {
    a[k] = J_WP.col(k).head<3>() * qd_max[k];
    gram.noalias() += a[k] * a[k].transpose();
    a_norm[k] = a[k].norm();
    largest_column = std::max(largest_column, a_norm[k]);
  }
  const double mean_eigenvalue = gram.trace() / 3.0;
  const double rank_floor = kGramRankTol * mean_eigenvalue * mean_eigenvalue * mean_eigenvalue;
  if (!(gram.determinant() > rank_floor)) return false;

  // Each triple's |det(a_i, a_j, a_k)| counts once for each of its three pairs.
  std::array<std::array<Vec3, kDualVertexMaxDof>, kDualVertexMaxDof> normal;
  std::array<std::array<double, kDualVertexMaxDof>, kDualVertexMaxDof> sum;  // i < j used
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      normal[i][j] = a[i].cross(a[j]);
      sum[i][j] = 0.0;
    }
  }
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      for (int k = j + 1; k < n; ++k) {
        const double d = std::abs(normal[i][j].dot(a[k]));
        sum[i][j] += d;
        sum[i][k] += d;
        sum[j][k] += d;
      }
    }
  }
  double best = kInf;
  int best_i = -1, best_j = -1;
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      const double denominator = std::abs(u.dot(normal[i][j]));
      if (!(denominator > 0.0)) continue;  // the two lines are parallel on the plane
      if (sum[i][j] < best * denominator) {
        best = sum[i][j] / denominator;
        best_i = i;
        best_j = j;
      }
    }
  }
  if (best_i < 0 || !std::isfinite(best)) return false;
  const double v = best;
  const Vec3& best_normal = normal[best_i][best_j];
  const Vec3 lambda = best_normal / u.dot(best_normal);
  const double lambda_norm = lambda.norm();

  // Every joint whose line misses the vertex saturates with the sign of a_k . lambda. A third
  // line through the vertex (a tie) is a third free joint: three lines meet only where their
  // a_k are coplanar, as the translational columns of a spherical wrist always are.
  JointVector x(n);
  Vec3 rest = v * u;
  int tied = -1;
  for (int k = 0; k < n; ++k) {
    x[k] = 0.0;
    if (k == best_i || k == best_j) continue;
    // A joint that does not move P (a wrist joint at the wrist centre) takes no part.
    if (!(a_norm[k] > kZeroRowTol * largest_column)) continue;
    const double slope = a[k].dot(lambda);
    if (!(std::abs(slope) > kDegenerateTol * a_norm[k] * lambda_norm)) {
      if (tied >= 0) return false;  // four lines through one vertex: the simplex decides
      tied = k;
      continue;
    }
    x[k] = slope > 0.0 ? 1.0 : -1.0;
    rest -= a[k] * x[k];
  }
  // a_i x_i + a_j x_j = rest, in the least-squares sense (consistent at the optimum).
  const Vec3& ai = a[best_i];
  const Vec3& aj = a[best_j];
  const double g11 = ai.squaredNorm(), g12 = ai.dot(aj), g22 = aj.squaredNorm();
  const double det = g11 * g22 - g12 * g12;
  if (!(det > kPrimalTol * g11 * g22)) return false;
  const double r1 = ai.dot(rest), r2 = aj.dot(rest);
  x[best_i] = (g22 * r1 - g12 * r2) / det;
  x[best_j] = (g11 * r2 - g12 * r1) / det;
  if (tied >= 0) {
    // The solutions form a line x + t w with w the plane relation of a_i, a_j, a_t:
    // [a_j, a_t] a_i + [a_t, a_i] a_j + [a_i, a_j] a_t = 0, [b, c] = (b x c) . normal.
    const Vec3& at = a[tied];
    const Vec3 normal = ai.cross(aj);
    const double w[3] = {aj.cross(at).dot(normal), at.cross(ai).dot(normal), normal.squaredNorm()};
    const int joints[3] = {best_i, best_j, tied};
    double lo = -kInf, hi = kInf;
    for (int f = 0; f < 3; ++f) {
      const double xf = x[joints[f]];
      if (w[f] == 0.0) continue;
      const double t1 = (-1.0 - xf) / w[f], t2 = (1.0 - xf) / w[f];
      lo = std::max(lo, std::min(t1, t2));
      hi = std::min(hi, std::max(t1, t2));
    }
    if (!(lo <= hi)) return false;
    const double t = std::clamp(0.0, lo, hi);
    for (int f = 0; f < 3; ++f) x[joints[f]] += t * w[f];
    if (std::abs(x[tied]) > 1.0 + kPrimalTol) return false;
  }
  if (std::abs(x[best_i]) > 1.0 + kPrimalTol || std::abs(x[best_j]) > 1.0 + kPrimalTol)
    return false;
  Vec3 residual = -v * u;
  for (int k = 0; k < n; ++k) residual += a[k] * x[k];
  if (residual.norm() > kPrimalTol * v_scale) return false;
  for (int k = 0; k < n; ++k) result.joint_velocity[k] = std::clamp(x[k], -1.0, 1.0) * qd_max[k];
  finish(J_WP, qd_max, u, v, v_scale, result);
  return true;
}

}  // namespace

bool solve_by_closed_form(OmegaConstraint omega, const Eigen::Ref<const Mat6X>& J_WP,
                          const Eigen::Ref<const VecX>& qd_max, const Vec3& u, const Vec3& axis,
                          double v_scale, VelocityResult& result) {
  const auto n = J_WP.cols();
  switch (omega) {
    case OmegaConstraint::kZero:
      return omega_zero_closed_form(J_WP, qd_max, u, v_scale, result);
    case OmegaConstraint::kFree:
      return omega_free_dual_vertices(J_WP, qd_max, u, v_scale, result);
    case OmegaConstraint::kAxis:
      return n == 6   ? omega_axis_closed_form<6>(J_WP, qd_max, u, axis, v_scale, result)
             : n == 7 ? omega_axis_closed_form<7>(J_WP, qd_max, u, axis, v_scale, result)
                      : false;
  }
  return false;
}

}  // namespace safetymap::detail
