#include "core/refine/refine.hpp"

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <exception>
#include <mutex>
#include <optional>
#include <thread>

#include "core/common/demand.hpp"
#include "core/common/error.hpp"
#include "core/refine/gradients.hpp"
#include "core/refine/nlopt_detail.hpp"
#include "core/velocity/velocity.hpp"

namespace safetymap {

const char* to_string(RefineAlgorithm algorithm) {
  switch (algorithm) {
    case RefineAlgorithm::kSlsqp:
      return "slsqp";
    case RefineAlgorithm::kMma:
      return "mma";
    case RefineAlgorithm::kCcsaq:
      return "ccsaq";
    case RefineAlgorithm::kCobyla:
      return "cobyla";
  }
  return "?";
}

const char* to_string(RefineObjective objective) {
  switch (objective) {
    case RefineObjective::kMassMax:
      return "mass_max";
    case RefineObjective::kMassMin:
      return "mass_min";
    case RefineObjective::kOmegaZeroMax:
      return "omega_zero_max";
    case RefineObjective::kOmegaFreeMax:
      return "omega_free_max";
  }
  return "?";
}

const char* to_string(VelocityFormulation formulation) {
  return formulation == VelocityFormulation::kLifted ? "lifted" : "value_function";
}

namespace {

/// NLopt's own constraint tolerance; points are accepted up to position_tolerance_m.
constexpr double kNloptConstraintTol = 1e-11;

bool is_velocity(RefineObjective o) {
  return o == RefineObjective::kOmegaZeroMax || o == RefineObjective::kOmegaFreeMax;
}

/// Larger is worse for a collision: every objective but kMassMin is a maximum.
bool is_maximum(RefineObjective o) {
  return o != RefineObjective::kMassMin;
}

/// The figures exactly as build_map computes them, so refined and sampled values compare bit
/// for bit (the refinement never reports a value from a different formula).
struct Figures {
  double mass_kg = 0.0;
  double omega_zero_mps = 0.0;
  double omega_free_mps = 0.0;
  Vec3 p_WR = Vec3::Zero();
};

/// One cuboid refinement at a time; owns the per-thread scratch.
class CellRefiner {
 public:
  CellRefiner(const Model& model, const SafetyMap& map, const RefineOptions& options)
      : model_(model),
        map_(map),
        options_(options),
        ws_(model),
        gws_(model),
        qd_max_(model.velocity_limits()),
        lower_(model.lower_limits()),
        upper_(model.upper_limits()),
        J_WR_(6, model.dof()) {}

  CuboidRefinement refine(int cuboid, int direction);
  std::int64_t evaluations() const { return total_evaluations_; }

 private:
  RefinedExtreme extreme(RefineObjective objective, const Cuboid& cuboid);
  std::optional<VecX> local_run(RefineObjective objective, const VecX& q_start, int& evaluations);
  Figures figures(const VecX& q);
  double figure(RefineObjective objective, const Figures& f) const;
  bool inside(const Vec3& p_WR) const;

  // NLopt callbacks (data = this).
  static double objective_cb(unsigned nx, const double* x, double* grad, void* data);
  static void box_cb(unsigned m, double* c, unsigned nx, const double* x, double* grad, void* data);
  static void lifted_cb(unsigned m, double* c, unsigned nx, const double* x, double* grad,
                        void* data);
  void evaluate(const double* x, bool need_gradient);

  const Model& model_;
  const SafetyMap& map_;
  const RefineOptions& options_;
  Workspace ws_;
  GradientWorkspace gws_;
  VelocitySolver solver_;
  VecX qd_max_, lower_, upper_;
  Mat6X J_WR_;
  MassGradient mass_gradient_;
  VelocityGradient velocity_gradient_;
  std::int64_t total_evaluations_ = 0;

  // The current problem.
  RefineObjective objective_ = RefineObjective::kMassMax;
  int direction_ = 0;
  Vec3 u_ = Vec3::UnitX();
  Eigen::AlignedBox3d box_;
  bool lifted_ = false;       // x = [q; w; v] with qd = w .* qd_max
  int rows_ = 3;              // equality rows of the lifted problem
  std::vector<int> eq_rows_;  // rows of J_R kept (rows identically zero dropped)

  // Evaluation cache: NLopt asks for the objective and the constraints at the same x.
  std::vector<double> x_;
  bool cached_ = false, cached_gradient_ = false;
  double f_ = 0.0;
  VecX df_;    // d f / d x
  Vec3 p_WR_;  // reference point at q
  Mat3X Jv_;   // d p_WR / d q
  VecX eq_;    // lifted equality residuals
  MatX deq_;   // their Jacobian (eq_rows_ x nx)
  VecX q_;     // q of x, clamped into the joint limits

  // Best feasible point of the current run.
  std::optional<VecX> best_q_;
  double best_f_ = 0.0;
  int run_evaluations_ = 0;
};

bool CellRefiner::inside(const Vec3& p_WR) const {
  const double tol = options_.position_tolerance_m;
  return (p_WR.array() >= box_.min().array() - tol).all() &&
         (p_WR.array() <= box_.max().array() + tol).all();
}

Figures CellRefiner::figures(const VecX& q) {
  compute_dynamics(model_, ws_, q);
  Figures f;
  f.p_WR = ws_.X_WE.apply(map_.params.p_ER);
  const Vec3 r_W = ws_.X_WE.R * map_.params.p_ER;
  f.mass_kg = reflected_mass(shift_pseudo_kinetic_energy(ws_.K_pseudo, r_W), u_).mass_kg;
  point_jacobian(ws_, map_.params.p_ER, J_WR_);
  const VelocityResult zero = solver_.omega_zero(J_WR_, qd_max_, u_);
  const VelocityResult free = solver_.omega_free(J_WR_, qd_max_, u_);
  for (const VelocityResult* r : {&zero, &free}) {
    if (r->status == VelocityStatus::kInvalidInput ||
        r->status == VelocityStatus::kNumericalFailure) {
      throw NotApplicable("refinement: velocity LP failed: " + r->message);
    }
  }
  f.omega_zero_mps = zero.velocity_mps;
  f.omega_free_mps = free.velocity_mps;
  return f;
}

double CellRefiner::figure(RefineObjective objective, const Figures& f) const {
  switch (objective) {
    case RefineObjective::kMassMax:
    case RefineObjective::kMassMin:
      return f.mass_kg;
    case RefineObjective::kOmegaZeroMax:
      return f.omega_zero_mps;
    case RefineObjective::kOmegaFreeMax:
      return f.omega_free_mps;
  }
  return 0.0;
}

void CellRefiner::evaluate(const double* x, bool need_gradient) {
  const int n = model_.dof();
  const int nx = static_cast<int>(x_.size());
  if (cached_ && (cached_gradient_ || !need_gradient) &&
      std::memcmp(x_.data(), x, sizeof(double) * x_.size()) == 0) {
    return;
  }
  std::copy(x, x + nx, x_.begin());
  cached_ = true;
  cached_gradient_ = need_gradient;
  for (int i = 0; i < n; ++i) q_[i] = std::clamp(x[i], lower_[i], upper_[i]);
  df_.setZero(nx);
  const Vec3& p_ER = map_.params.p_ER;
  if (!is_velocity(objective_)) {
    // f = s = u^T K_pseudo_R,vv u = 1 / m_u: minimised for the maximum mass, maximised for the
    // minimum.
    compute_dynamics(model_, ws_, q_);
    const Vec3 r_W = ws_.X_WE.R * p_ER;
    const Mat6 K_pseudo_R = shift_pseudo_kinetic_energy(ws_.K_pseudo, r_W);
    f_ = u_.dot(K_pseudo_R.topLeftCorner<3, 3>() * u_);
    if (need_gradient) {
      reflected_mass_gradient(model_, ws_, gws_, p_ER, u_, mass_gradient_);
      df_.head(n) = mass_gradient_.d_inverse_mass;
    }
  } else {
    forward_kinematics(model_, ws_, q_);
    tip_jacobian(model_, ws_);
    const OmegaConstraint omega = objective_ == RefineObjective::kOmegaZeroMax
                                      ? OmegaConstraint::kZero
                                      : OmegaConstraint::kFree;
    if (lifted_) {
      // f = v; equalities J_R(q) (w .* qd_max) - v [u; 0] = 0.
      f_ = x[2 * n];
      df_[2 * n] = 1.0;
      if (need_gradient) {
        point_jacobian_derivative(model_, ws_, p_ER, gws_);
        J_WR_ = gws_.J_WP;
      } else {
        point_jacobian(ws_, p_ER, J_WR_);
      }
      VecX qd(n);
      for (int j = 0; j < n; ++j) qd[j] = x[n + j] * qd_max_[j];
      const int m = static_cast<int>(eq_rows_.size());
      eq_.resize(m);
      if (need_gradient) deq_.setZero(m, nx);
      for (int r = 0; r < m; ++r) {
        const int row = eq_rows_[static_cast<std::size_t>(r)];
        const double u_row = row < 3 ? u_[row] : 0.0;
        eq_[r] = J_WR_.row(row).dot(qd) - x[2 * n] * u_row;
        if (need_gradient) {
          for (int k = 0; k < n; ++k) {
            deq_(r, k) = gws_.dJ_WP_dq[static_cast<std::size_t>(k)].row(row).dot(qd);
            deq_(r, n + k) = J_WR_(row, k) * qd_max_[k];
          }
          deq_(r, 2 * n) = -u_row;
        }
      }
    } else {
      if (need_gradient) {
        velocity_gradient(omega, model_, ws_, gws_, solver_, p_ER, u_, qd_max_, velocity_gradient_);
        J_WR_ = gws_.J_WP;
        f_ = velocity_gradient_.result.velocity_mps;
        df_.head(n) = velocity_gradient_.d_velocity;
      } else {
        point_jacobian(ws_, p_ER, J_WR_);
        const VelocityResult r = solver_.solve(omega, J_WR_, qd_max_, u_);
        if (r.status == VelocityStatus::kInvalidInput ||
            r.status == VelocityStatus::kNumericalFailure) {
          throw NotApplicable("refinement: velocity LP failed: " + r.message);
        }
        f_ = r.velocity_mps;
      }
    }
  }
  p_WR_ = ws_.X_WE.apply(p_ER);
  if (need_gradient) {
    if (is_velocity(objective_)) {
      Jv_ = J_WR_.topRows<3>();
    } else {
      Jv_ = gws_.J_WP.topRows<3>();
    }
  }
}

double CellRefiner::objective_cb(unsigned nx, const double* x, double* grad, void* data) {
  auto* self = static_cast<CellRefiner*>(data);
  if (self->options_.cancel && self->options_.cancel->load()) throw nlopt::forced_stop();
  self->evaluate(x, grad != nullptr);
  if (grad) std::copy(self->df_.data(), self->df_.data() + nx, grad);
  ++self->run_evaluations_;
  // Keep the best feasible point seen. For the lifted problem the candidate's true value is the
  // LP at its q (>= v when the equalities hold), re-evaluated after the run.
  bool feasible = self->inside(self->p_WR_);
  if (self->lifted_) {
    feasible = feasible && self->eq_.cwiseAbs().maxCoeff() <= 1e-9;
  }
  if (feasible) {
    const bool minimise_f = self->objective_ == RefineObjective::kMassMax;
    const bool better =
        !self->best_q_ || (minimise_f ? self->f_ < self->best_f_ : self->f_ > self->best_f_);
    if (better) {
      self->best_q_ = self->q_;
      self->best_f_ = self->f_;
    }
  }
  return self->f_;
}

void CellRefiner::box_cb(unsigned m, double* c, unsigned nx, const double* x, double* grad,
                         void* data) {
  SM_DEMAND(m == 6);
  auto* self = static_cast<CellRefiner*>(data);
  self->evaluate(x, grad != nullptr);
  const int n = self->model_.dof();
  // c = [p - max; min - p] <= 0, gradients +-J_R,v (zero in the lifted w and v).
  for (int a = 0; a < 3; ++a) {
    c[a] = self->p_WR_[a] - self->box_.max()[a];
    c[3 + a] = self->box_.min()[a] - self->p_WR_[a];
  }
  if (grad) {
    std::fill(grad, grad + m * nx, 0.0);
    for (int a = 0; a < 3; ++a) {
      for (int j = 0; j < n; ++j) {
        grad[a * nx + j] = self->Jv_(a, j);
        grad[(3 + a) * nx + j] = -self->Jv_(a, j);
      }
    }
  }
}

void CellRefiner::lifted_cb(unsigned m, double* c, unsigned nx, const double* x, double* grad,
                            void* data) {
  auto* self = static_cast<CellRefiner*>(data);
  SM_DEMAND(m == self->eq_rows_.size());
  self->evaluate(x, grad != nullptr);
  for (unsigned i = 0; i < m; ++i) {
    c[i] = self->eq_[i];
    if (grad) {
      for (unsigned j = 0; j < nx; ++j) grad[i * nx + j] = self->deq_(i, j);
    }
  }
}

std::optional<VecX> CellRefiner::local_run(RefineObjective objective, const VecX& q_start,
                                           int& evaluations) {
  const int n = model_.dof();
  objective_ = objective;
  const bool velocity = is_velocity(objective);
  const RefineAlgorithm algorithm =
      velocity ? options_.velocity_algorithm : options_.mass_algorithm;
  rows_ = objective == RefineObjective::kOmegaZeroMax ? 6 : 3;
  lifted_ = velocity && options_.velocity_formulation == VelocityFormulation::kLifted;
  VelocityResult start_lp;
  if (lifted_) {
    forward_kinematics(model_, ws_, q_start);
    tip_jacobian(model_, ws_);
    point_jacobian(ws_, map_.params.p_ER, J_WR_);
    start_lp = solver_.solve(rows_ == 6 ? OmegaConstraint::kZero : OmegaConstraint::kFree, J_WR_,
                             qd_max_, u_);
    // Rows of [J_R qd_max, u] that vanish at the start (a planar arm's z rows) would be 0 = 0
    // constraints with zero gradients, which SLSQP cannot handle: drop them. A row that is zero
    // here by coincidence only loses guidance: the candidate is re-evaluated by the exact LP.
    eq_rows_.clear();
    const double scale = (J_WR_.cwiseAbs() * qd_max_).maxCoeff();
    for (int row = 0; row < rows_; ++row) {
      const double u_row = row < 3 ? std::abs(u_[row]) : 0.0;
      const double size = J_WR_.row(row).cwiseAbs().dot(qd_max_);
      if (size > 1e-12 * scale || u_row > 0.0) eq_rows_.push_back(row);
    }
    // NLopt takes no more equalities than variables: such short chains use the value function.
    if (static_cast<int>(eq_rows_.size()) > 2 * n + 1) lifted_ = false;
  }
  const int nx = lifted_ ? 2 * n + 1 : n;

  std::vector<double> x(q_start.data(), q_start.data() + n);
  std::vector<double> lo(lower_.data(), lower_.data() + n), hi(upper_.data(), upper_.data() + n);
  if (lifted_) {
    // Start at the LP optimum of the start configuration: a feasible point.
    for (int j = 0; j < n; ++j) {
      x.push_back(start_lp.joint_velocity.size() == n ? start_lp.joint_velocity[j] / qd_max_[j]
                                                      : 0.0);
      lo.push_back(-1.0);
      hi.push_back(1.0);
    }
    x.push_back(start_lp.velocity_mps);
    lo.push_back(0.0);
    hi.push_back(HUGE_VAL);
  }
  x_.assign(static_cast<std::size_t>(nx), 0.0);
  q_.resize(n);
  cached_ = false;
  eq_.resize(0);
  best_q_.reset();
  run_evaluations_ = 0;

  nlopt::opt opt(detail::nlopt_algorithm(algorithm), static_cast<unsigned>(nx));
  opt.set_lower_bounds(lo);
  opt.set_upper_bounds(hi);
  if (objective == RefineObjective::kMassMax) {
    opt.set_min_objective(objective_cb, this);
  } else {
    opt.set_max_objective(objective_cb, this);
  }
  opt.add_inequality_mconstraint(box_cb, this, std::vector<double>(6, kNloptConstraintTol));
  if (lifted_) {
    opt.add_equality_mconstraint(lifted_cb, this, std::vector<double>(eq_rows_.size(), 1e-12));
  }
  opt.set_xtol_rel(options_.xtol_rel);
  opt.set_ftol_rel(options_.ftol_rel);
  opt.set_maxeval(options_.max_evaluations);
  if (!detail::uses_gradient(algorithm)) {
    // Derivative-free: steps of about 3 degrees (the default scales with the joint range and
    // leaves a 25 cm cuboid at once).
    opt.set_initial_step(std::vector<double>(static_cast<std::size_t>(nx), 0.05));
  }
  double f = 0.0;
  try {
    opt.optimize(x, f);
  } catch (const std::exception&) {
    // Round-off limits, a forced stop or an algorithm failure: keep the best point seen.
  }
  evaluations += run_evaluations_;
  total_evaluations_ += run_evaluations_;
  if (options_.cancel && options_.cancel->load()) throw Cancelled();
  if (lifted_) {
    // The final configuration is a candidate too: its LP value is re-evaluated by the caller.
    VecX q_final(n);
    for (int i = 0; i < n; ++i)
      q_final[i] = std::clamp(x[static_cast<std::size_t>(i)], lower_[i], upper_[i]);
    if (!best_q_) return q_final;
  }
  return best_q_;
}

RefinedExtreme CellRefiner::extreme(RefineObjective objective, const Cuboid& cuboid) {
  const int D = map_.num_directions();
  const std::vector<double>& values =
      objective == RefineObjective::kOmegaZeroMax   ? map_.omega_zero_mps
      : objective == RefineObjective::kOmegaFreeMax ? map_.omega_free_mps
                                                    : map_.reflected_mass_kg;
  const int d = direction_;
  const bool maximum = is_maximum(objective);
  auto value = [&](std::int32_t k) { return values[static_cast<std::size_t>(k) * D + d]; };
  // Samples from the most extreme down, ties broken by sample index (deterministic).
  std::vector<std::int32_t> order = cuboid.samples;
  std::sort(order.begin(), order.end(), [&](std::int32_t a, std::int32_t b) {
    const double va = value(a), vb = value(b);
    if (va != vb) return maximum ? va > vb : va < vb;
    return a < b;
  });
  // Starts: the most extreme sample, then the next most extreme at least start_separation_rad
  // from every start so far (other basins, e.g. the other elbow branch), then, if fewer than k
  // are that far apart, the most extreme of the rest.
  const std::size_t k =
      std::min<std::size_t>(static_cast<std::size_t>(options_.starts), order.size());
  std::vector<std::int32_t> starts{order.front()};
  std::vector<char> taken(order.size(), 0);
  taken[0] = 1;
  for (std::size_t i = 1; i < order.size() && starts.size() < k; ++i) {
    const VecX q = map_.configuration(order[i]);
    bool far = true;
    for (std::int32_t s : starts)
      far = far && (q - map_.configuration(s)).norm() >= options_.start_separation_rad;
    if (far) {
      starts.push_back(order[i]);
      taken[i] = 1;
    }
  }
  for (std::size_t i = 1; i < order.size() && starts.size() < k; ++i) {
    if (!taken[i]) starts.push_back(order[i]);
  }
  RefinedExtreme out;
  out.refined_run = true;
  out.sampled_sample = order.front();
  out.sampled = value(out.sampled_sample);
  out.refined = out.sampled;
  out.q = map_.configuration(out.sampled_sample);
  out.p_WR = map_.X_WE[static_cast<std::size_t>(out.sampled_sample)].apply(map_.params.p_ER);
  if (maximum && std::isinf(out.sampled)) return out;  // nothing is larger
  for (std::int32_t start : starts) {
    const VecX q_start = map_.configuration(start);
    const std::optional<VecX> candidate = local_run(objective, q_start, out.evaluations);
    if (!candidate) continue;
    SM_DEMAND(candidate->size() == model_.dof());
    const Figures f = figures(*candidate);
    if (!inside(f.p_WR)) continue;
    const double v = figure(objective, f);
    if (maximum ? v > out.refined : v < out.refined) {
      out.refined = v;
      out.q = *candidate;
      out.p_WR = f.p_WR;
      out.improved = true;
    }
    if (maximum && std::isinf(out.refined)) break;
  }
  return out;
}

CuboidRefinement CellRefiner::refine(int cuboid, int direction) {
  const Cuboid& c = map_.cuboids[static_cast<std::size_t>(cuboid)];
  direction_ = direction;
  u_ = map_.params.directions[static_cast<std::size_t>(direction)];
  box_ = c.bounds;
  if (map_.params.bounds) box_ = box_.intersection(*map_.params.bounds);
  CuboidRefinement out;
  out.cuboid = cuboid;
  out.direction = direction;
  out.box = box_;
  if (options_.mass) {
    out.mass_max = extreme(RefineObjective::kMassMax, c);
    out.mass_min = extreme(RefineObjective::kMassMin, c);
  }
  if (options_.velocities) {
    out.omega_zero_max = extreme(RefineObjective::kOmegaZeroMax, c);
    out.omega_free_max = extreme(RefineObjective::kOmegaFreeMax, c);
  }
  return out;
}

void check_inputs(const Model& model, const SafetyMap& map, const RefineOptions& options) {
  if (map.dof != model.dof()) {
    throw InvalidInput("map has " + std::to_string(map.dof) + " joints but model '" + model.name() +
                       "' has " + std::to_string(model.dof()));
  }
  if (map.q.size() != static_cast<std::size_t>(map.size() * map.dof) ||
      map.reflected_mass_kg.size() != static_cast<std::size_t>(map.size() * map.num_directions())) {
    throw InvalidInput("map: sample arrays have inconsistent sizes");
  }
  if (options.starts < 1) {
    throw InvalidInput("starts = " + std::to_string(options.starts) + " must be at least 1");
  }
  if (options.max_evaluations < 1) {
    throw InvalidInput("max_evaluations = " + std::to_string(options.max_evaluations) +
                       " must be at least 1");
  }
  if (!std::isfinite(options.start_separation_rad) || options.start_separation_rad < 0.0) {
    throw InvalidInput("start_separation_rad = " + format_number(options.start_separation_rad) +
                       " must be finite and >= 0");
  }
  if (!std::isfinite(options.position_tolerance_m) || options.position_tolerance_m < 0.0) {
    throw InvalidInput("position_tolerance_m = " + format_number(options.position_tolerance_m) +
                       " must be finite and >= 0");
  }
  if (!(options.xtol_rel >= 0.0) || !(options.ftol_rel >= 0.0)) {
    throw InvalidInput("xtol_rel and ftol_rel must be >= 0");
  }
  for (RefineAlgorithm a : {options.mass_algorithm, options.velocity_algorithm}) {
    if (a != RefineAlgorithm::kSlsqp && a != RefineAlgorithm::kMma &&
        a != RefineAlgorithm::kCcsaq && a != RefineAlgorithm::kCobyla) {
      throw InvalidInput("unknown refinement algorithm " + std::to_string(static_cast<int>(a)));
    }
  }
  if (options.velocities && options.velocity_formulation == VelocityFormulation::kLifted &&
      (options.velocity_algorithm == RefineAlgorithm::kMma ||
       options.velocity_algorithm == RefineAlgorithm::kCcsaq)) {
    throw InvalidInput(
        std::string("velocity_algorithm = ") + to_string(options.velocity_algorithm) +
        " has no equality constraints; the lifted formulation needs slsqp or cobyla");
  }
  for (int c : options.cuboids) {
    if (c < 0 || c >= static_cast<int>(map.cuboids.size())) {
      throw InvalidInput("cuboid id " + std::to_string(c) + " is not in the map (0.." +
                         std::to_string(static_cast<int>(map.cuboids.size()) - 1) + ")");
    }
  }
  for (int d : options.directions) {
    if (d < 0 || d >= map.num_directions()) {
      throw InvalidInput("direction index " + std::to_string(d) + " is not in the map (0.." +
                         std::to_string(map.num_directions() - 1) + ")");
    }
  }
}

}  // namespace

CuboidRefinement refine_cuboid(const Model& model, const SafetyMap& map, int cuboid, int direction,
                               const RefineOptions& options) {
  RefineOptions one = options;
  one.cuboids = {cuboid};
  one.directions = {direction};
  check_inputs(model, map, one);
  CellRefiner refiner(model, map, one);
  return refiner.refine(cuboid, direction);
}

MapRefinement refine_map(const Model& model, const SafetyMap& map, const RefineOptions& options) {
  check_inputs(model, map, options);
  std::vector<int> cuboids = options.cuboids, directions = options.directions;
  if (cuboids.empty()) {
    for (int c = 0; c < static_cast<int>(map.cuboids.size()); ++c) cuboids.push_back(c);
  }
  if (directions.empty()) {
    for (int d = 0; d < map.num_directions(); ++d) directions.push_back(d);
  }
  std::vector<std::pair<int, int>> tasks;
  for (int c : cuboids) {
    for (int d : directions) tasks.emplace_back(c, d);
  }
  MapRefinement result;
  result.cells.resize(tasks.size());

  std::atomic<std::size_t> next{0};
  std::size_t done = 0;
  std::int64_t evaluations = 0;
  bool failed = false;
  std::exception_ptr error;
  std::mutex mutex;
  std::condition_variable changed;
  auto stop = [&] { return options.cancel && options.cancel->load(); };
  auto worker = [&] {
    try {
      CellRefiner refiner(model, map, options);
      for (std::size_t t = next++; t < tasks.size(); t = next++) {
        {
          std::lock_guard lock(mutex);
          if (failed) break;
        }
        if (stop()) throw Cancelled();
        result.cells[t] = refiner.refine(tasks[t].first, tasks[t].second);
        std::lock_guard lock(mutex);
        ++done;
        changed.notify_all();
      }
      std::lock_guard lock(mutex);
      evaluations += refiner.evaluations();
    } catch (...) {
      std::lock_guard lock(mutex);
      if (!error) error = std::current_exception();
      failed = true;
      changed.notify_all();
    }
  };
  int threads = options.threads > 0
                    ? options.threads
                    : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  threads = static_cast<int>(std::min<std::size_t>(static_cast<std::size_t>(threads),
                                                   std::max<std::size_t>(1, tasks.size())));
  if (options.progress) options.progress(0.0);
  std::vector<std::thread> pool;
  const int extra = options.progress ? threads : threads - 1;
  for (int t = 0; t < extra; ++t) pool.emplace_back(worker);
  if (options.progress) {
    // The calling thread reports progress after every finished cell.
    std::unique_lock lock(mutex);
    std::size_t reported = 0;
    while (!failed && done < tasks.size()) {
      if (done != reported) {
        reported = done;
        const double fraction = static_cast<double>(done) / static_cast<double>(tasks.size());
        lock.unlock();
        options.progress(fraction);
        lock.lock();
        continue;
      }
      changed.wait(lock);
    }
  } else {
    worker();
  }
  for (std::thread& t : pool) t.join();
  if (error) std::rethrow_exception(error);
  if (stop()) throw Cancelled();
  if (options.progress) options.progress(1.0);
  result.evaluations = evaluations;
  return result;
}

std::vector<RefinedRegion> refined_iso_summaries(const CuboidRefinement& cell,
                                                 const IsoOptions& iso) {
  if (!cell.mass_max.refined_run || !cell.mass_min.refined_run ||
      !cell.omega_free_max.refined_run) {
    throw InvalidInput("refined_iso_summaries: cuboid " + std::to_string(cell.cuboid) +
                       " needs mass and velocities refined");
  }
  std::vector<RefinedRegion> out;
  for (const std::string& name : iso.regions) {
    const SafeVelocity low = safe_velocity(cell.mass_max.refined, name, iso.contact);
    const SafeVelocity high = safe_velocity(cell.mass_min.refined, name, iso.contact);
    RefinedRegion r;
    r.region = body_region(name).name;
    r.permitted = low.permitted;
    r.safe_velocity_min_mps = low.v_max_m_per_s;
    r.safe_velocity_max_mps = high.v_max_m_per_s;
    r.robot_velocity_max_mps = cell.omega_free_max.refined;
    r.robot_may_be_faster = r.robot_velocity_max_mps > r.safe_velocity_min_mps;
    out.push_back(std::move(r));
  }
  return out;
}

BuildRefinement validated(const BuildRefinement& refinement) {
  BuildRefinement out = refinement;
  if (out.starts < 1 || out.starts > kMaxRefineStarts) {
    throw InvalidInput("refine_starts = " + std::to_string(out.starts) + " must be 1 to " +
                       std::to_string(kMaxRefineStarts));
  }
  for (std::size_t i = 0; i < out.cuboids.size(); ++i) {
    if (out.cuboids[i] < 0) {
      throw InvalidInput("refine_cuboids[" + std::to_string(i) +
                         "] = " + std::to_string(out.cuboids[i]) + " must be >= 0");
    }
  }
  std::sort(out.cuboids.begin(), out.cuboids.end());
  out.cuboids.erase(std::unique(out.cuboids.begin(), out.cuboids.end()), out.cuboids.end());
  if (!out.enabled) out = BuildRefinement{};  // off has a single identity
  return out;
}

void check_cuboids(const BuildRefinement& refinement, const SafetyMap& map) {
  for (int c : refinement.cuboids) {
    if (c >= static_cast<int>(map.cuboids.size())) {
      throw InvalidInput("refine_cuboids: cuboid " + std::to_string(c) +
                         " does not exist; the map has " + std::to_string(map.cuboids.size()) +
                         " cuboids");
    }
  }
}

const CuboidRefinement* find_cell(const MapRefinement& refinement, int cuboid, int direction) {
  for (const CuboidRefinement& cell : refinement.cells) {
    if (cell.cuboid == cuboid && cell.direction == direction) return &cell;
  }
  return nullptr;
}

std::vector<RegionSummary> map_iso_summaries(const SafetyMap& map, int cuboid, int direction,
                                             const IsoOptions& iso, const CuboidRefinement* cell) {
  std::vector<RegionSummary> regions = map_iso_summaries(map, cuboid, direction, iso);
  if (!cell) return regions;
  const std::vector<RefinedRegion> refined = refined_iso_summaries(*cell, iso);
  for (std::size_t i = 0; i < regions.size(); ++i) {
    RegionSummary& r = regions[i];
    r.refined = true;
    r.safe_velocity_mps.min = refined[i].safe_velocity_min_mps;
    r.safe_velocity_mps.max = refined[i].safe_velocity_max_mps;
    r.robot_velocity_max_mps = refined[i].robot_velocity_max_mps;
    r.robot_may_be_faster = refined[i].robot_may_be_faster;
  }
  return regions;
}

}  // namespace safetymap
