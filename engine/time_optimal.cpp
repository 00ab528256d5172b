#include "engine/time_optimal.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <exception>
#include <limits>
#include <optional>
#include <system_error>
#include <thread>

#include "core/common/error.hpp"
#include "core/model/workspace.hpp"

namespace safetymap::engine {

// ---- The path ----

JointSpline JointSpline::from_slopes(const std::vector<double>& s, const std::vector<VecX>& q,
                                     const MatX& slopes) {
  JointSpline out;
  if (s.size() < 2 || q.size() != s.size() ||
      slopes.cols() != static_cast<Eigen::Index>(s.size())) {
    throw InvalidInput("a spline needs at least 2 knots, with one position and slope each");
  }
  out.knots_ = s;
  const Eigen::Index n = q.front().size();
  const Eigen::Index segments = static_cast<Eigen::Index>(s.size()) - 1;
  out.c0_.resize(n, segments);
  out.c1_.resize(n, segments);
  out.c2_.resize(n, segments);
  out.c3_.resize(n, segments);
  for (Eigen::Index k = 0; k < segments; ++k) {
    const double dx = s[static_cast<std::size_t>(k) + 1] - s[static_cast<std::size_t>(k)];
    for (Eigen::Index j = 0; j < n; ++j) {
      const double y0 = q[static_cast<std::size_t>(k)][j];
      const double slope = (q[static_cast<std::size_t>(k) + 1][j] - y0) / dx;
      const double s0 = slopes(j, k), s1 = slopes(j, k + 1);
      // scipy's CubicHermiteSpline coefficients, in its order of operations.
      const double t = (s0 + s1 - 2.0 * slope) / dx;
      out.c3_(j, k) = t / dx;
      out.c2_(j, k) = (slope - s0) / dx - t;
      out.c1_(j, k) = s0;
      out.c0_(j, k) = y0;
    }
  }
  return out;
}

JointSpline JointSpline::not_a_knot(const std::vector<double>& s, const std::vector<VecX>& q) {
  const std::size_t m = s.size();
  if (m < 2 || q.size() != m) {
    throw InvalidInput("a spline needs at least 2 knots, with one position each");
  }
  const Eigen::Index n = q.front().size();
  MatX slopes(n, static_cast<Eigen::Index>(m));
  std::vector<double> dx(m - 1);
  MatX slope(n, static_cast<Eigen::Index>(m - 1));
  for (std::size_t k = 0; k + 1 < m; ++k) {
    dx[k] = s[k + 1] - s[k];
    slope.col(static_cast<Eigen::Index>(k)) = (q[k + 1] - q[k]) / dx[k];
  }
  if (m == 2) {
    slopes.col(0) = slope.col(0);
    slopes.col(1) = slope.col(0);
    return from_slopes(s, q, slopes);
  }
  if (m == 3) {
    // scipy: the parabola through the three points.
    const VecX f012 = (slope.col(1) - slope.col(0)) / (s[2] - s[0]);
    for (Eigen::Index k = 0; k < 3; ++k) {
      const double x = s[static_cast<std::size_t>(k)];
      slopes.col(k) = slope.col(0) + f012 * (2.0 * x - s[0] - s[1]);
    }
    return from_slopes(s, q, slopes);
  }
  // The tridiagonal system for the slopes (scipy's CubicSpline, not-a-knot at both ends),
  // solved by elimination without pivoting: every pivot is positive for increasing knots.
  std::vector<double> sub(m, 0.0), diag(m, 0.0), sup(m, 0.0);
  MatX rhs(n, static_cast<Eigen::Index>(m));
  const auto col = [](std::size_t k) { return static_cast<Eigen::Index>(k); };
  {
    const double d = s[2] - s[0];
    diag[0] = dx[1];
    sup[0] = d;
    rhs.col(0) = ((dx[0] + 2.0 * d) * dx[1] * slope.col(0) + dx[0] * dx[0] * slope.col(1)) / d;
  }
  for (std::size_t i = 1; i + 1 < m; ++i) {
    sub[i] = dx[i];
    diag[i] = 2.0 * (dx[i - 1] + dx[i]);
    sup[i] = dx[i - 1];
    rhs.col(col(i)) = 3.0 * (dx[i] * slope.col(col(i - 1)) + dx[i - 1] * slope.col(col(i)));
  }
  {
    const double d = s[m - 1] - s[m - 3];
    sub[m - 1] = d;
    diag[m - 1] = dx[m - 3];
    rhs.col(col(m - 1)) = (dx[m - 2] * dx[m - 2] * slope.col(col(m - 3)) +
                           (2.0 * d + dx[m - 2]) * dx[m - 3] * slope.col(col(m - 2))) /
                          d;
  }
  for (std::size_t i = 1; i < m; ++i) {
    const double w = sub[i] / diag[i - 1];
    diag[i] -= w * sup[i - 1];
    rhs.col(col(i)) -= w * rhs.col(col(i - 1));
  }
  slopes.col(col(m - 1)) = rhs.col(col(m - 1)) / diag[m - 1];
  for (std::size_t i = m - 1; i-- > 0;) {
    slopes.col(col(i)) = (rhs.col(col(i)) - sup[i] * slopes.col(col(i + 1))) / diag[i];
  }
  return from_slopes(s, q, slopes);
}

JointSpline JointSpline::hermite(const std::vector<double>& s, const std::vector<VecX>& q,
                                 const std::vector<VecX>& dq) {
  if (s.size() < 2 || q.size() != s.size() || dq.size() != s.size()) {
    throw InvalidInput("a spline needs at least 2 knots, with one position and slope each");
  }
  MatX slopes(q.front().size(), static_cast<Eigen::Index>(s.size()));
  for (std::size_t k = 0; k < s.size(); ++k) slopes.col(static_cast<Eigen::Index>(k)) = dq[k];
  return from_slopes(s, q, slopes);
}

void JointSpline::evaluate(double s, Eigen::Ref<VecX> q, Eigen::Ref<VecX> dq,
                           Eigen::Ref<VecX> ddq) const {
  s = std::clamp(s, knots_.front(), knots_.back());
  const auto after = std::upper_bound(knots_.begin(), knots_.end(), s);
  const Eigen::Index k = std::clamp<Eigen::Index>((after - knots_.begin()) - 1, 0, c0_.cols() - 1);
  const double h = s - knots_[static_cast<std::size_t>(k)];
  for (Eigen::Index j = 0; j < c0_.rows(); ++j) {
    const double c1 = c1_(j, k), c2 = c2_(j, k), c3 = c3_(j, k);
    q[j] = c0_(j, k) + h * (c1 + h * (c2 + h * c3));
    dq[j] = c1 + h * (2.0 * c2 + h * 3.0 * c3);
    ddq[j] = 2.0 * c2 + h * 6.0 * c3;
  }
}

JointSpline path_spline(const std::vector<TrajectoryWaypoint>& waypoints) {
  std::vector<double> s;
  std::vector<VecX> q, dq;
  s.reserve(waypoints.size());
  q.reserve(waypoints.size());
  for (const TrajectoryWaypoint& w : waypoints) {
    s.push_back(w.t_s);
    q.push_back(w.q);
    if (w.qd) dq.push_back(*w.qd);
  }
  if (!dq.empty()) return JointSpline::hermite(s, q, dq);
  return JointSpline::not_a_knot(s, q);
}

// ---- The solver ----

void validate_time_optimal(const Model& model, const TimeOptimalRequest& request) {
  validate_trajectory(model, request.path);
  const VecX& a = request.acceleration_limits;
  if (a.size() != model.dof()) {
    throw InvalidInput("acceleration_limits has " + std::to_string(a.size()) +
                       " values but the robot has " + std::to_string(model.dof()) + " joints");
  }
  const std::vector<std::string> names = model.joint_names();
  for (Eigen::Index j = 0; j < a.size(); ++j) {
    if (!(a[j] > 0.0) || !std::isfinite(a[j])) {
      throw InvalidInput("acceleration_limits[" + std::to_string(j) + "] ('" +
                         names[static_cast<std::size_t>(j)] + "') = " + format_number(a[j]) +
                         " must be positive and finite");
    }
  }
  if (request.grid_points < 2 || request.grid_points > kMaxTimeOptimalGrid) {
    throw InvalidInput("grid_points = " + std::to_string(request.grid_points) +
                       " must be between 2 and " + std::to_string(kMaxTimeOptimalGrid));
  }
  if (!(request.output_period_s >= kMinOutputPeriodS) || !std::isfinite(request.output_period_s)) {
    throw InvalidInput("output_period_s = " + format_number(request.output_period_s) +
                       " must be finite and at least " + format_number(kMinOutputPeriodS) + " s");
  }
  if (request.threads < 0 || request.threads > kMaxTimeOptimalThreads) {
    throw InvalidInput("threads = " + std::to_string(request.threads) +
                       " must be between 0 (every core) and " +
                       std::to_string(kMaxTimeOptimalThreads));
  }
}

std::size_t time_optimal_states(int grid_points) {
  const auto N = static_cast<std::size_t>(grid_points);
  return N + 1 + N * (kVerificationFactor - 1);
}

int state_threads(int requested, std::size_t states) {
  const unsigned cores = std::thread::hardware_concurrency();
  const std::size_t wanted =
      requested > 0 ? static_cast<std::size_t>(requested) : std::max(1u, cores);
  // A thread is worth starting for kMinStatesPerThread states or more.
  return static_cast<int>(std::clamp<std::size_t>(states / kMinStatesPerThread, 1, wanted));
}

namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

// a u + b x <= c.
struct Row {
  double a = 0.0, b = 0.0, c = 0.0;
};

// What bounds x at a grid point.
struct GridBound {
  TimeOptimalLimit limit = TimeOptimalLimit::kJointVelocity;
  int joint = -1, point = -1, region = -1;
};

struct Ratios {
  double iso = 0.0, velocity = 0.0, acceleration = 0.0;
};

bool same_bits(double a, double b) {
  return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b);
}

// Every buffer of one solve, sized once.
struct Solver {
  const Model& model;
  Workspace& ws;
  const TimeOptimalRequest& request;
  const JointSpline& spline;
  const SpeedLimitPlan& plan;
  const std::atomic<bool>* cancel;
  int n = 0, N = 0;
  double s0 = 0.0, s1 = 0.0, delta = 0.0;
  VecX lower, upper, v_max;
  MatX dq, ddq;                   // n x (N + 1): q'(s_i), q''(s_i)
  std::vector<double> xmax;       // per grid point, before tightening
  std::vector<GridBound> bound;   // what gives xmax
  std::vector<double> vel_scale;  // per interval: factor on xmax at both its ends
  std::vector<double> acc_scale;  // per interval: factor on the acceleration limits
  std::vector<double> hi, x, u;   // controllable sets [0, hi_i], the profile
  // One interval's 4 n acceleration rows and 2 of K_{i+1}, split by the sign of a (each in the
  // order built): upper_rows bound u from above, lower_rows from below, flat_rows bound x alone.
  std::vector<Row> upper_rows, lower_rows, flat_rows;
  std::size_t upper_count = 0, lower_count = 0, flat_count = 0;
  std::vector<Ratios> interval_ratios;
  // The profile interval_ratios were verified for: an interval whose x at both ends and u are
  // bit for bit those of the last re-check has the same ratios (the re-check is a function of
  // them and the path alone), so later re-checks skip it.
  std::vector<double> verified_x, verified_u;
  bool verified_once = false;
  // Likewise for the solves: after the first, an interval is solved again only when its bounds
  // were tightened (retightened) or what it depends on changed (hi_changed, the x before it), since
  // each step of both passes is a function of those alone.
  std::vector<char> retightened, hi_changed;
  bool solved_once = false;
  // The grid's bounds for the reply: per point and grid point (points x (N + 1)) |J_P q'(s_i)|
  // and the permitted speed (NaN: no motion); per grid point min_j v_j / |q_j'(s_i)|.
  MatX unit_speed, permitted;
  std::vector<double> joint_sdot_max;
  // The ISO ratio at each re-check sample at s-dot = 1: speeds scale with s-dot, and the
  // direction, the mass and the permitted speed do not depend on it, so the ratio at any s-dot is
  // s-dot times this. Filled once by evaluate_states (the path does not change between solves).
  std::vector<double> iso_at_unit_speed;
  Eigen::MatrixXi grid_region;   // per point and grid point: the binding region (-1: no motion)
  VecX q, dq_s, ddq_s, qd, qdd;  // scratch at one s
  std::vector<std::string> joint_names;

  // One thread's scratch for evaluating states (evaluate_states): a workspace of its own (the
  // caller's for the calling thread) and the state's results.
  struct StateScratch {
    explicit StateScratch(Workspace& w, int dof) : ws(w), q(dof), dq(dof), ddq(dof) {}
    Workspace& ws;
    StateSpeedLimit state;
    VecX q, dq, ddq;
  };

  Solver(const Model& m, Workspace& w, const TimeOptimalRequest& r, const JointSpline& sp,
         const SpeedLimitPlan& p, const std::atomic<bool>* c)
      : model(m), ws(w), request(r), spline(sp), plan(p), cancel(c) {
    n = model.dof();
    N = request.grid_points;
    s0 = spline.front();
    s1 = spline.back();
    delta = (s1 - s0) / N;
    lower = model.lower_limits();
    upper = model.upper_limits();
    v_max = plan.qd_max;
    const auto points = static_cast<std::size_t>(N) + 1;
    dq.resize(n, N + 1);
    ddq.resize(n, N + 1);
    xmax.assign(points, kInfinity);
    const auto checked = static_cast<Eigen::Index>(plan.point_names.size());
    unit_speed.setZero(checked, N + 1);
    permitted.setConstant(checked, N + 1, std::numeric_limits<double>::quiet_NaN());
    joint_sdot_max.assign(points, kInfinity);
    bound.assign(points, GridBound{});
    vel_scale.assign(points - 1, 1.0);
    acc_scale.assign(points - 1, 1.0);
    hi.assign(points, 0.0);
    x.assign(points, 0.0);
    u.assign(points - 1, 0.0);
    upper_rows.assign(static_cast<std::size_t>(4 * n + 2), Row{});
    lower_rows.assign(static_cast<std::size_t>(4 * n + 2), Row{});
    flat_rows.assign(static_cast<std::size_t>(4 * n + 2), Row{});
    verified_x.assign(points, 0.0);
    retightened.assign(points - 1, 0);
    hi_changed.assign(points, 0);
    verified_u.assign(points - 1, 0.0);
    interval_ratios.assign(points - 1, Ratios{});
    iso_at_unit_speed.assign((points - 1) * kVerificationFactor, 0.0);
    grid_region.setConstant(checked, N + 1, -1);
    q.resize(n);
    dq_s.resize(n);
    ddq_s.resize(n);
    qd.resize(n);
    qdd.resize(n);
    joint_names = model.joint_names();
  }

  void check_cancel() const {
    if (cancel && cancel->load(std::memory_order_relaxed)) throw Cancelled();
  }

  double grid_s(int i) const { return i == N ? s1 : s0 + i * delta; }

  void check_in_limits(const VecX& q_s, double s) const {
    for (int j = 0; j < n; ++j) {
      if (q_s[j] >= lower[j] && q_s[j] <= upper[j]) continue;
      throw InvalidInput("the spline through the waypoints leaves the limits of joint '" +
                         joint_names[static_cast<std::size_t>(j)] + "' at s = " + format_number(s) +
                         " s: q = " + format_number(q_s[j]) + " is outside [" +
                         format_number(lower[j]) + ", " + format_number(upper[j]) +
                         "] (add waypoints where the path overshoots)");
    }
  }

  [[noreturn]] void no_contact_permitted(const StateSpeedLimit& state, int point, double s) const {
    const PointSpeed& ps = state.sample.points[static_cast<std::size_t>(point)];
    const auto& regions = plan.points[static_cast<std::size_t>(point)].regions;
    const std::string region =
        ps.region >= 0 ? regions[static_cast<std::size_t>(ps.region)] : std::string("?");
    throw InvalidInput("point '" + plan.point_names[static_cast<std::size_t>(point)] +
                       "' moves at s = " + format_number(s) + " s towards region '" + region +
                       "', which permits no contact of this type: no timing of the path is safe");
  }

  // The states: the N + 1 grid points, then each interval's re-check samples after its first
  // (that one is the grid point), in this order; errors are those of this order.
  std::size_t state_count() const { return time_optimal_states(N); }

  // State `index` at s-dot = 1: its point speeds, permitted speeds and ISO ratio. Every state
  // writes its own entries alone, so states may be evaluated on several threads at once.
  void evaluate_state(std::size_t index, StateScratch& scratch) {
    check_cancel();
    StateSpeedLimit& state = scratch.state;
    if (index <= static_cast<std::size_t>(N)) {
      const int i = static_cast<int>(index);
      const double s = grid_s(i);
      spline.evaluate(s, scratch.q, dq.col(i), ddq.col(i));
      check_in_limits(scratch.q, s);
      speed_limit_at(model, scratch.ws, request.path, plan, scratch.q, dq.col(i), state);
      // The re-check's first sample of interval i is this state (the same s, q and q').
      if (i < N) iso_at_unit_speed[index * kVerificationFactor] = state.max_ratio;
      for (std::size_t p = 0; p < state.sample.points.size(); ++p) {
        const PointSpeed& ps = state.sample.points[p];
        const auto row = static_cast<Eigen::Index>(p);
        unit_speed(row, i) = ps.speed_mps;
        if (!ps.permitted_mps) continue;  // no motion
        permitted(row, i) = *ps.permitted_mps;
        grid_region(row, i) = ps.region;
        if (!(*ps.permitted_mps > 0.0)) no_contact_permitted(state, static_cast<int>(p), s);
      }
      return;
    }
    const std::size_t sub = index - static_cast<std::size_t>(N) - 1;
    const std::size_t k = sub / (kVerificationFactor - 1);
    const int m = 1 + static_cast<int>(sub % (kVerificationFactor - 1));
    const double s = grid_s(static_cast<int>(k)) + m * delta / kVerificationFactor;
    spline.evaluate(s, scratch.q, scratch.dq, scratch.ddq);
    check_in_limits(scratch.q, s);
    speed_limit_at(model, scratch.ws, request.path, plan, scratch.q, scratch.dq, state);
    if (!std::isfinite(state.max_ratio)) no_contact_permitted(state, *state.limiting, s);
    iso_at_unit_speed[k * kVerificationFactor + static_cast<std::size_t>(m)] = state.max_ratio;
  }

  // Every state, in contiguous runs on `threads` threads (the calling one included). The results
  // do not depend on the number of threads: each state is evaluated alone. The error thrown is
  // the one at the lowest state index, as one thread would have met it first.
  void evaluate_states(int threads) {
    const std::size_t total = state_count();
    const auto T = static_cast<std::size_t>(threads);
    constexpr std::size_t kNone = std::numeric_limits<std::size_t>::max();
    std::atomic<std::size_t> lowest_failure{kNone};
    std::vector<std::exception_ptr> errors(T);
    std::vector<std::size_t> failed_at(T, kNone);
    const auto run = [&](std::size_t t) {
      const std::size_t end = total * (t + 1) / T;
      std::size_t index = total * t / T;
      try {
        // Each thread allocates its own scratch, so that no two threads write to one cache line
        // (q, q' and the workspace's arrays are small).
        std::optional<Workspace> own;
        if (t > 0) own.emplace(model);
        StateScratch scratch(t > 0 ? *own : ws, n);
        for (; index < end; ++index) {
          if (index > lowest_failure.load(std::memory_order_relaxed)) return;
          evaluate_state(index, scratch);
        }
      } catch (...) {
        errors[t] = std::current_exception();
        failed_at[t] = index;
        std::size_t seen = lowest_failure.load(std::memory_order_relaxed);
        while (index < seen && !lowest_failure.compare_exchange_weak(seen, index)) {
        }
      }
    };
    {
      std::vector<std::jthread> workers;
      workers.reserve(T - 1);
      std::size_t started = 1;
      // A thread the system cannot start (a container's task limit): its run is the calling
      // thread's, after its own; the result is the same.
      for (; started < T; ++started) {
        try {
          workers.emplace_back(run, started);
        } catch (const std::system_error&) {
          break;
        }
      }
      run(0);
      for (std::size_t t = started; t < T; ++t) run(t);
    }  // joined
    const auto first = std::min_element(failed_at.begin(), failed_at.end());
    if (*first != kNone)
      std::rethrow_exception(errors[static_cast<std::size_t>(first - failed_at.begin())]);
  }

  // xmax and its bound at every grid point, from q'(s_i) and the grid points' states.
  void grid_bounds() {
    for (int i = 0; i <= N; ++i) {
      const auto k = static_cast<std::size_t>(i);
      for (int j = 0; j < n; ++j) {
        const double rate = std::abs(dq(j, i));
        if (!(rate > 0.0)) continue;
        joint_sdot_max[k] = std::min(joint_sdot_max[k], v_max[j] / rate);
        const double limit = (v_max[j] / rate) * (v_max[j] / rate);
        if (limit < xmax[k]) {
          xmax[k] = limit;
          bound[k] = GridBound{TimeOptimalLimit::kJointVelocity, j, -1, -1};
        }
      }
      for (Eigen::Index p = 0; p < unit_speed.rows(); ++p) {
        if (grid_region(p, i) < 0) continue;  // no motion
        const double ratio = permitted(p, i) / unit_speed(p, i);
        if (ratio * ratio < xmax[k]) {
          xmax[k] = ratio * ratio;
          bound[k] =
              GridBound{TimeOptimalLimit::kPointSpeed, -1, static_cast<int>(p), grid_region(p, i)};
        }
      }
    }
  }

  double xmax_tightened(int i) const {
    double scale = 1.0;
    if (i > 0) scale = std::min(scale, vel_scale[static_cast<std::size_t>(i) - 1]);
    if (i < N) scale = std::min(scale, vel_scale[static_cast<std::size_t>(i)]);
    return xmax[static_cast<std::size_t>(i)] * scale;
  }

  // Interval i's rows in (u_i, x_i): accelerations at s_i and at s_{i+1} (with x_{i+1} =
  // x_i + 2 delta u_i), and x_{i+1} in [0, hi_next].
  void build_rows(int i, double hi_next) {
    upper_count = lower_count = flat_count = 0;
    const auto add = [this](double a, double b, double c) {
      if (a > 0.0) {
        upper_rows[upper_count++] = {a, b, c};
      } else if (a == 0.0) {
        flat_rows[flat_count++] = {a, b, c};
      } else {
        lower_rows[lower_count++] = {a, b, c};
      }
    };
    const double scale = acc_scale[static_cast<std::size_t>(i)];
    for (int j = 0; j < n; ++j) {
      const double limit = request.acceleration_limits[j] * scale;
      const double a0 = dq(j, i), b0 = ddq(j, i);
      const double a1 = dq(j, i + 1) + 2.0 * delta * ddq(j, i + 1), b1 = ddq(j, i + 1);
      add(a0, b0, limit);
      add(-a0, -b0, limit);
      add(a1, b1, limit);
      add(-a1, -b1, limit);
    }
    add(2.0 * delta, 1.0, hi_next);
    add(-2.0 * delta, -1.0, 0.0);
  }

  // The largest x with some u satisfying every row (x = 0, u = 0 always does): Fourier-Motzkin
  // elimination of u, exact for the two-variable LP.
  double largest_controllable(double upper_x) const {
    double best = upper_x;
    for (std::size_t f = 0; f < flat_count; ++f) {
      const Row& flat = flat_rows[f];
      if (flat.b > 0.0) best = std::min(best, flat.c / flat.b);
    }
    for (std::size_t l = 0; l < lower_count; ++l) {
      const Row& low = lower_rows[l];
      for (std::size_t h = 0; h < upper_count; ++h) {
        const Row& high = upper_rows[h];
        // u >= (c_l - b_l x) / a_l and u <= (c_h - b_h x) / a_h.
        const double alpha = low.b * high.a - high.b * low.a;
        const double beta = low.c * high.a - high.c * low.a;
        if (alpha > 0.0) best = std::min(best, beta / alpha);
      }
    }
    return std::max(0.0, best);
  }

  void solve() {
    hi[static_cast<std::size_t>(N)] = 0.0;
    hi_changed[static_cast<std::size_t>(N)] = 0;
    for (int i = N - 1; i >= 0; --i) {
      check_cancel();
      const auto k = static_cast<std::size_t>(i);
      // xmax_tightened(i) reads the scales of intervals i - 1 and i, the rows those of i.
      const bool bounds_changed = retightened[k] != 0 || (i > 0 && retightened[k - 1] != 0);
      if (solved_once && !bounds_changed && hi_changed[k + 1] == 0) {
        hi_changed[k] = 0;
        continue;
      }
      build_rows(i, hi[k + 1]);
      const double value = largest_controllable(xmax_tightened(i));
      hi_changed[k] = same_bits(value, hi[k]) ? 0 : 1;
      hi[k] = value;
    }
    x[0] = 0.0;
    bool x_changed = false;  // x[k] differs from the last solve's
    for (int i = 0; i < N; ++i) {
      check_cancel();
      const auto k = static_cast<std::size_t>(i);
      if (solved_once && !x_changed && hi_changed[k + 1] == 0 && retightened[k] == 0) continue;
      build_rows(i, hi[k + 1]);
      double u_max = kInfinity;
      for (std::size_t h = 0; h < upper_count; ++h) {
        const Row& row = upper_rows[h];
        u_max = std::min(u_max, (row.c - row.b * x[k]) / row.a);
      }
      const double next = std::clamp(x[k] + 2.0 * delta * u_max, 0.0, hi[k + 1]);
      u[k] = (next - x[k]) / (2.0 * delta);
      x_changed = !same_bits(next, x[k + 1]);
      x[k + 1] = next;
    }
    std::fill(retightened.begin(), retightened.end(), 0);
    solved_once = true;
  }

  // Every limit from scratch at kVerificationFactor sub-intervals per interval, s-dot and s-ddot
  // as the discretisation has them (x linear in s, s-ddot constant per interval). The ISO ratios
  // at s-dot = 1 come from the states (iso_at_unit_speed, evaluate_states).
  Ratios verify() {
    Ratios worst;
    for (int i = 0; i < N; ++i) {
      check_cancel();
      const auto k = static_cast<std::size_t>(i);
      if (verified_once && same_bits(x[k], verified_x[k]) &&
          same_bits(x[k + 1], verified_x[k + 1]) && same_bits(u[k], verified_u[k])) {
        const Ratios& interval = interval_ratios[k];
        worst.iso = std::max(worst.iso, interval.iso);
        worst.velocity = std::max(worst.velocity, interval.velocity);
        worst.acceleration = std::max(worst.acceleration, interval.acceleration);
        continue;
      }
      Ratios interval;
      for (int m = 0; m <= kVerificationFactor; ++m) {
        const double s =
            m == kVerificationFactor ? grid_s(i + 1) : grid_s(i) + m * delta / kVerificationFactor;
        const double xs = m == kVerificationFactor
                              ? x[k + 1]
                              : std::max(0.0, x[k] + (x[k + 1] - x[k]) * m / kVerificationFactor);
        const double sdot = std::sqrt(xs);
        spline.evaluate(s, q, dq_s, ddq_s);
        qd = dq_s * sdot;
        qdd = dq_s * u[k] + ddq_s * xs;
        for (int j = 0; j < n; ++j) {
          interval.acceleration =
              std::max(interval.acceleration, std::abs(qdd[j]) / request.acceleration_limits[j]);
          interval.velocity = std::max(interval.velocity, std::abs(qd[j]) / v_max[j]);
        }
        // The end is the next interval's start (the same state), except for the last one,
        // which ends at rest.
        if (m == kVerificationFactor) continue;
        const double unit =
            iso_at_unit_speed[k * kVerificationFactor + static_cast<std::size_t>(m)];
        interval.iso = std::max(interval.iso, unit * sdot);
      }
      interval_ratios[k] = interval;
      worst.iso = std::max(worst.iso, interval.iso);
      worst.velocity = std::max(worst.velocity, interval.velocity);
      worst.acceleration = std::max(worst.acceleration, interval.acceleration);
    }
    verified_x = x;
    verified_u = u;
    verified_once = true;
    return worst;
  }

  // Scales the bounds of every interval above 1 + kVerificationTolerance by its ratio.
  int tighten() {
    int tightened = 0;
    for (std::size_t k = 0; k < interval_ratios.size(); ++k) {
      const Ratios& r = interval_ratios[k];
      const double speed = std::max(r.iso, r.velocity);
      bool changed = false;
      if (speed > 1.0 + kVerificationTolerance) {
        vel_scale[k] /= speed * speed;
        changed = true;
      }
      if (r.acceleration > 1.0 + kVerificationTolerance) {
        acc_scale[k] /= r.acceleration;
        changed = true;
      }
      tightened += changed ? 1 : 0;
      if (changed) retightened[k] = 1;
    }
    return tightened;
  }

  // What holds interval i back: the velocity bound at both its ends (the smaller ratio of the
  // two; the same bound where x follows it) or the tightest acceleration.
  GridBound limiting(int i) const {
    const auto k = static_cast<std::size_t>(i);
    GridBound best = bound[k];
    double best_ratio = -1.0;
    const double start = xmax_tightened(i), end = xmax_tightened(i + 1);
    if (std::isfinite(start) && std::isfinite(end) && start > 0.0 && end > 0.0) {
      best_ratio = std::sqrt(std::min(x[k] / start, x[k + 1] / end));
      if (x[k + 1] / end < x[k] / start) best = bound[k + 1];
    }
    const double scale = acc_scale[k];
    for (int j = 0; j < n; ++j) {
      const double limit = request.acceleration_limits[j] * scale;
      const double at_start = std::abs(dq(j, i) * u[k] + ddq(j, i) * x[k]);
      const double at_end = std::abs(dq(j, i + 1) * u[k] + ddq(j, i + 1) * x[k + 1]);
      const double ratio = std::max(at_start, at_end) / limit;
      if (ratio > best_ratio) {
        best_ratio = ratio;
        best = GridBound{TimeOptimalLimit::kJointAcceleration, j, -1, -1};
      }
    }
    return best;
  }
};

bool same_limit(const LimitingStretch& a, const GridBound& b) {
  return a.limit == b.limit && a.joint == b.joint && a.point == b.point && a.region == b.region;
}

}  // namespace

TimeOptimalTrajectory time_optimal_trajectory(const Model& model, Workspace& ws,
                                              const TimeOptimalRequest& request,
                                              const std::atomic<bool>* cancel) {
  validate_time_optimal(model, request);
  check_workspace(model, ws);
  const SpeedLimitPlan plan = plan_speed_limit(model, request.path);
  const JointSpline spline = path_spline(request.path.waypoints);
  TimeOptimalTrajectory out;
  out.point_names = plan.point_names;
  for (const PlannedPoint& p : plan.points) out.regions.push_back(p.regions);
  out.hermite = request.path.waypoints.front().qd.has_value();
  out.warnings.push_back(
      out.hermite ? "path: the cubic Hermite spline through the waypoints and their given joint "
                    "velocities, over their time stamps"
                  : "path: the not-a-knot cubic spline through the waypoints over their time "
                    "stamps (scipy's CubicSpline default)");
  out.warnings.push_back(
      "timing: rest to rest on " + std::to_string(request.grid_points) +
      " grid intervals uniform in s; joint accelerations held at both ends of every interval; "
      "every limit re-checked at " +
      std::to_string(kVerificationFactor) + " sub-intervals per interval");
  out.warnings.insert(out.warnings.end(), plan.notes.begin(), plan.notes.end());

  Solver solver(model, ws, request, spline, plan, cancel);
  solver.evaluate_states(state_threads(request.threads, solver.state_count()));
  solver.grid_bounds();
  Ratios verified;
  for (out.passes = 1;; ++out.passes) {
    solver.solve();
    verified = solver.verify();
    out.converged = verified.iso <= 1.0 + kVerificationTolerance &&
                    verified.velocity <= 1.0 + kVerificationTolerance &&
                    verified.acceleration <= 1.0 + kVerificationTolerance;
    if (out.converged || out.passes == kMaxTimeOptimalPasses) break;
    out.tightened_intervals += solver.tighten();
  }
  out.verified_max_ratio = verified.iso;
  out.verified_joint_velocity_ratio = verified.velocity;
  out.verified_joint_acceleration_ratio = verified.acceleration;
  if (out.tightened_intervals > 0) {
    out.warnings.push_back(std::to_string(out.tightened_intervals) +
                           " interval bounds tightened after the re-check (" +
                           std::to_string(out.passes) + " solves)");
  }
  if (!out.converged) {
    out.warnings.push_back("not converged: after " + std::to_string(out.passes) +
                           " solves the re-check still exceeds a limit (ISO ratio " +
                           format_number(verified.iso) + ", joint velocity ratio " +
                           format_number(verified.velocity) + ", joint acceleration ratio " +
                           format_number(verified.acceleration) + ")");
  }

  // Time along the grid.
  const int N = request.grid_points;
  out.grid.resize(static_cast<std::size_t>(N) + 1);
  double t = request.path.waypoints.front().t_s;
  for (int i = 0; i <= N; ++i) {
    const auto k = static_cast<std::size_t>(i);
    if (i > 0) {
      const double speed_sum = std::sqrt(solver.x[k - 1]) + std::sqrt(solver.x[k]);
      if (!(speed_sum > 0.0)) {
        throw InvalidInput(
            "the path cannot move between s = " + format_number(solver.grid_s(i - 1)) +
            " s and s = " + format_number(solver.grid_s(i)) + " s: every limit there is zero");
      }
      t += 2.0 * solver.delta / speed_sum;
    }
    const double sddot = i < N ? solver.u[k] : solver.u[k - 1];
    out.grid[k] = {solver.grid_s(i), t, std::sqrt(solver.x[k]), sddot};
  }
  const double t0 = out.grid.front().t_s;
  out.duration_s = out.grid.back().t_s - t0;

  // What holds each stretch back.
  for (int i = 0; i < N; ++i) {
    const GridBound b = solver.limiting(i);
    const auto k = static_cast<std::size_t>(i);
    if (out.limiting.empty() || !same_limit(out.limiting.back(), b)) {
      out.limiting.push_back({i, i, out.grid[k].s, out.grid[k + 1].s, out.grid[k].t_s,
                              out.grid[k + 1].t_s, b.limit, b.joint, b.point, b.region});
    } else {
      LimitingStretch& last = out.limiting.back();
      last.last_interval = i;
      last.s_end = out.grid[k + 1].s;
      last.t_end = out.grid[k + 1].t_s;
    }
  }

  out.grid_speed_per_sdot_mps = std::move(solver.unit_speed);
  out.grid_permitted_mps = std::move(solver.permitted);
  out.grid_joint_sdot_max = std::move(solver.joint_sdot_max);

  // The sampled trajectory: q(s(t)) with s-ddot constant per interval.
  const double period = request.output_period_s;
  const double periods = std::floor(out.duration_s / period);
  if (!(periods + 2.0 <= static_cast<double>(request.max_output_samples))) {
    throw InvalidInput("the time-optimal trajectory lasts " + format_number(out.duration_s) +
                       " s: at output_period_s = " + format_number(period) + " s that is " +
                       format_number(periods + 2.0) + " samples; at most " +
                       std::to_string(request.max_output_samples) +
                       " are returned (raise output_period_s)");
  }
  auto regular = static_cast<std::size_t>(periods) + 1;
  if (t0 + static_cast<double>(regular - 1) * period > out.grid.back().t_s) --regular;
  const bool end_on_grid = t0 + static_cast<double>(regular - 1) * period == out.grid.back().t_s;
  const std::size_t samples = regular + (end_on_grid ? 0 : 1);
  const auto n = static_cast<Eigen::Index>(model.dof());
  out.sample_t_s.resize(samples);
  out.sample_q.resize(n, static_cast<Eigen::Index>(samples));
  out.sample_qd.resize(n, static_cast<Eigen::Index>(samples));
  out.sample_qdd.resize(n, static_cast<Eigen::Index>(samples));
  std::size_t interval = 0;
  for (std::size_t m = 0; m < samples; ++m) {
    if (m % 1024 == 0) solver.check_cancel();
    const bool last = m + 1 == samples;
    const double ts = last ? out.grid.back().t_s : t0 + static_cast<double>(m) * period;
    while (interval + 1 < static_cast<std::size_t>(N) && ts >= out.grid[interval + 1].t_s) {
      ++interval;
    }
    const TimeOptimalGridPoint& a = out.grid[interval];
    const TimeOptimalGridPoint& b = out.grid[interval + 1];
    const double sddot = solver.u[interval];
    double s = b.s, sdot = b.sdot;
    if (!last) {
      const double tau = std::clamp(ts - a.t_s, 0.0, b.t_s - a.t_s);
      sdot = std::max(0.0, a.sdot + sddot * tau);
      s = std::clamp(a.s + a.sdot * tau + 0.5 * sddot * tau * tau, a.s, b.s);
    }
    const auto c = static_cast<Eigen::Index>(m);
    spline.evaluate(s, out.sample_q.col(c), solver.dq_s, solver.ddq_s);
    out.sample_t_s[m] = ts;
    out.sample_qd.col(c) = solver.dq_s * sdot;
    out.sample_qdd.col(c) = solver.dq_s * sddot + solver.ddq_s * (sdot * sdot);
  }
  return out;
}

}  // namespace safetymap::engine
