#include "core/velocity/box_lp.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <utility>

#include "core/common/demand.hpp"

namespace safetymap::detail {
namespace {

// Tolerances (docs/velocity.md, "Tolerances"). They are relative: pivot choices and the rank
// test use entries relative to each row's norm, the tableau B^-1 C does not depend on row
// scaling, and every variable is of order one (|x_j| <= 1, x_0 = v / v_scale <= 1).
constexpr double kRankTol = 1e-10;         // LU stops when max remaining |entry| <= this * first
constexpr double kCostTol = 1e-11;         // reduced costs at or below are zero (optimality)
constexpr double kPivotTol = 1e-11;        // tableau entries at or below neither block nor pivot
constexpr double kFeasTol = 1e-12;         // Harris ratio-test relaxation of the bounds
constexpr double kDegenerateStep = 1e-14;  // a step this short counts as degenerate
constexpr double kZeroValue = 1e-12;       // x_0 at or below: the optimum is x_0 = 0
constexpr double kInf = std::numeric_limits<double>::infinity();

}  // namespace

bool BoxLp::commit_row(double zero_tol) {
  SM_DEMAND(num_rows_ < kMaxRows);
  auto& row = T_[num_rows_];
  double norm2 = 0.0;
  double max_abs = 0.0;
  for (int j = 0; j < num_vars_; ++j) {
    norm2 += row[j] * row[j];
    max_abs = std::max(max_abs, std::abs(row[j]));
  }
  const double norm = std::sqrt(norm2);
  if (norm == 0.0 || norm <= zero_tol) return false;
  std::fill(row.begin() + num_vars_, row.begin() + width_, 0.0);
  // The row is not rescaled (the tableau B^-1 C does not depend on row scaling); only the
  // pivot choices and the rank test use entries relative to the row's norm.
  row_scale_[num_rows_] = 1.0 / norm;
  row_max_[num_rows_] = max_abs / norm;
  ++num_rows_;
  return true;
}

// Gauss-Jordan elimination with complete pivoting, on rows of fixed width W. Pivot row = the
// largest remaining row maximum relative to the row's norm (kept up to date by the elimination
// itself), pivot column = the largest entry of that row. Forward elimination stops when every
// remaining entry is <= kRankTol times the first pivot: those rows are dependent and dropped.
// Back substitution then leaves the tableau B^-1 C (pivot columns = initial basis). Entries of
// eliminated columns are set to exactly 0 so that whole-row updates leave them at 0.
template <int W>
void BoxLp::eliminate() {
  const int m = num_rows_;
  const int N = num_vars_;
  std::array<int, kMaxRows> pivot_col{};
  int r = 0;
  double first = 0.0;
  for (int k = 0; k < std::min(m, N); ++k) {
    int p = k;  // branch-free argmax (the comparisons are unpredictable)
    double best = row_max_[k];
    for (int i = k + 1; i < m; ++i) {
      const bool larger = row_max_[i] > best;
      best = larger ? row_max_[i] : best;
      p = larger ? i : p;
    }
    if (k == 0) first = best;
    if (!(best > kRankTol * first)) break;
    if (p != k) {
      std::swap_ranges(T_[p].begin(), T_[p].begin() + W, T_[k].begin());
      std::swap(row_max_[p], row_max_[k]);
      std::swap(row_scale_[p], row_scale_[k]);
    }
    std::array<double, W> t;  // a local copy: no aliasing with the rows being updated
    std::copy_n(T_[k].begin(), W, t.begin());
    int q = 0;
    double t_max = std::abs(t[0]);
    for (int c = 1; c < N; ++c) {
      const double a = std::abs(t[c]);
      const bool larger = a > t_max;
      t_max = larger ? a : t_max;
      q = larger ? c : q;
    }
    pivot_col[k] = q;
    const double inv = 1.0 / t[q];
    for (int i = k + 1; i < m; ++i) {
      auto& row = T_[i];
      const double f = row[q] * inv;
      if (f == 0.0) continue;  // row_max_[i] stays valid: its entry in column q is 0
      for (int c = 0; c < W; ++c) row[c] -= f * t[c];
      row[q] = 0.0;
      double max_abs = 0.0;
      for (int c = 0; c < W; ++c) max_abs = std::max(max_abs, std::abs(row[c]));
      row_max_[i] = max_abs * row_scale_[i];
    }
    r = k + 1;
  }
  rank_ = r;
  for (int i = r - 1; i >= 0; --i) {
    std::array<double, W> t;
    std::copy_n(T_[i].begin(), W, t.begin());
    for (int k = i + 1; k < r; ++k) {
      const double f = t[pivot_col[k]];
      if (f == 0.0) continue;
      const auto& below = T_[k];
      for (int c = 0; c < W; ++c) t[c] -= f * below[c];
      t[pivot_col[k]] = 0.0;
    }
    const double inv = 1.0 / t[pivot_col[i]];
    for (int c = 0; c < W; ++c) T_[i][c] = t[c] * inv;
    T_[i][pivot_col[i]] = 1.0;
  }
  for (int c = 0; c < N; ++c) row_of_[c] = -1;
  for (int i = 0; i < r; ++i) {
    basic_[i] = pivot_col[i];
    row_of_[pivot_col[i]] = i;
  }
}

void BoxLp::factorize() {
  switch (width_) {
    case 8:
      eliminate<8>();
      break;
    case 16:
      eliminate<16>();
      break;
    case 24:
      eliminate<24>();
      break;
    case 32:
      eliminate<32>();
      break;
    default:
      eliminate<kRowWidth>();
      break;
  }
  const int N = num_vars_;
  const int r = rank_;
  for (int c = 0; c < N; ++c) {
    lower_[c] = -1.0;
    upper_[c] = 1.0;
    x_[c] = 0.0;  // feasible start; nonbasic s sit inside their bounds ("superbasic")
  }
  lower_[0] = 0.0;
  upper_[0] = kInf;
  // Reduced costs d = e_0 - c_B^T B^-1 C.
  auto& d = T_[r];
  if (row_of_[0] >= 0) {
    const auto& t = T_[row_of_[0]];
    for (int c = 0; c < N; ++c) d[c] = -t[c];
    d[0] = 0.0;
  } else {
    for (int c = 0; c < N; ++c) d[c] = 0.0;
    d[0] = 1.0;
  }
}

void BoxLp::pivot(int row, int col) {
  const int N = num_vars_;
  auto& p = T_[row];
  assert(std::abs(p[col]) > kPivotTol);
  const double inv = 1.0 / p[col];
  for (int c = 0; c < N; ++c) p[c] *= inv;
  for (int i = 0; i <= rank_; ++i) {
    if (i == row) continue;
    auto& t = T_[i];
    const double f = t[col];
    if (f != 0.0) {
      for (int c = 0; c < N; ++c) t[c] -= f * p[c];
    }
    t[col] = 0.0;
  }
  p[col] = 1.0;
  row_of_[basic_[row]] = -1;
  basic_[row] = col;
  row_of_[col] = row;
}

// Bounded-variable primal simplex from x = 0: Dantzig pricing, Harris two-pass ratio test,
// Bland's rule after N consecutive degenerate steps, and a final push of superbasic variables
// to a bound so that the answer is a vertex.
BoxLp::Outcome BoxLp::iterate() {
  const int r = rank_;
  const int N = num_vars_;
  const int bland_after = bland_after_ >= 0 ? bland_after_ : N;
  const auto& d = T_[r];
  int degenerate = 0;
  for (iterations_ = 0;; ++iterations_) {
    if (iterations_ >= max_iterations()) return Outcome::kIterationLimit;
    const bool bland = degenerate >= bland_after;
    int enter = -1;
    double sigma = 0.0;
    double best = 0.0;
    for (int c = 0; c < N; ++c) {
      if (row_of_[c] >= 0) continue;
      double dir = 0.0;
      if (d[c] > kCostTol && x_[c] < upper_[c]) dir = 1.0;
      if (d[c] < -kCostTol && x_[c] > lower_[c]) dir = -1.0;
      if (dir == 0.0 || std::abs(d[c]) <= best) continue;
      enter = c;
      sigma = dir;
      best = std::abs(d[c]);
      if (bland) break;
    }
    if (enter < 0) {
      if (x_[0] <= kZeroValue) return Outcome::kOptimal;  // x_0 = 0: no vertex needed
      // Optimal; move a remaining superbasic variable to a bound (objective unchanged).
      for (int c = 0; c < N && enter < 0; ++c) {
        if (row_of_[c] < 0 && x_[c] > lower_[c] && x_[c] < upper_[c]) {
          enter = c;
          sigma = d[c] >= 0.0 ? 1.0 : -1.0;
        }
      }
      if (enter < 0) return Outcome::kOptimal;
    }

    // Ratio test; the basic variable of row i moves by -alpha_i per unit step.
    const double range = sigma > 0.0 ? upper_[enter] - x_[enter] : x_[enter] - lower_[enter];
    std::array<double, kMaxRows> ratio;
    double theta_max = range;  // Harris pass 1: longest step with bounds relaxed by kFeasTol
    double theta_min = range;  // exact shortest step (Bland)
    for (int i = 0; i < r; ++i) {
      const double alpha = sigma * T_[i][enter];
      const int b = basic_[i];
      double slack = kInf;
      if (alpha > kPivotTol) slack = x_[b] - lower_[b];
      if (alpha < -kPivotTol) slack = upper_[b] - x_[b];
      ratio[i] = kInf;
      if (slack == kInf) continue;
      slack = std::max(slack, 0.0);
      ratio[i] = slack / std::abs(alpha);
      theta_max = std::min(theta_max, (slack + kFeasTol) / std::abs(alpha));
      theta_min = std::min(theta_min, ratio[i]);
    }
    if (theta_max == kInf) return Outcome::kUnbounded;
    int leave = -1;  // tableau row; -1 = bound flip of the entering variable
    double theta = range;
    if (range > (bland ? theta_min : theta_max)) {
      // Harris pass 2: of the rows blocking within theta_max take the largest |alpha|; under
      // Bland's rule the smallest column among the exact ties.
      double best_alpha = 0.0;
      int best_col = N;
      for (int i = 0; i < r; ++i) {
        if (ratio[i] == kInf) continue;
        if (bland) {
          if (ratio[i] <= theta_min && basic_[i] < best_col) {
            best_col = basic_[i];
            leave = i;
          }
        } else if (ratio[i] <= theta_max && std::abs(T_[i][enter]) > best_alpha) {
          best_alpha = std::abs(T_[i][enter]);
          leave = i;
        }
      }
      SM_DEMAND(leave >= 0);
      theta = ratio[leave];
    }
    degenerate = theta <= kDegenerateStep ? degenerate + 1 : 0;

    x_[enter] += sigma * theta;
    for (int i = 0; i < r; ++i) x_[basic_[i]] -= sigma * theta * T_[i][enter];
    if (leave < 0) {
      x_[enter] = sigma > 0.0 ? upper_[enter] : lower_[enter];
    } else {
      const int b = basic_[leave];
      x_[b] = sigma * T_[leave][enter] > 0.0 ? lower_[b] : upper_[b];
      pivot(leave, enter);
    }
  }
}

// Basic values recomputed from the nonbasic ones, x_B = -T_N x_N (removes the drift of the step
// updates) and clamped into the bounds (Harris may leave them up to kFeasTol outside).
void BoxLp::basic_values() {
  const int N = num_vars_;
  std::array<int, kMaxVars> nonbasic;
  int num_nonbasic = 0;
  for (int c = 0; c < N; ++c)
    if (row_of_[c] < 0) nonbasic[num_nonbasic++] = c;
  for (int i = 0; i < rank_; ++i) {
    double value = 0.0;
    for (int k = 0; k < num_nonbasic; ++k) value -= T_[i][nonbasic[k]] * x_[nonbasic[k]];
    x_[basic_[i]] = value;
  }
  for (int c = 0; c < N; ++c) x_[c] = std::clamp(x_[c], lower_[c], upper_[c]);
}

BoxLp::Outcome BoxLp::solve() {
  SM_DEMAND(num_vars_ >= 1 && num_vars_ <= kMaxVars);
  factorize();
  const Outcome outcome = iterate();
  if (outcome == Outcome::kOptimal) basic_values();
  return outcome;
}

}  // namespace safetymap::detail
