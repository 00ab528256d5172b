#include "core/refine/redundancy.hpp"

#include <Eigen/Cholesky>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <optional>

#include "core/common/demand.hpp"
#include "core/common/error.hpp"
#include "core/refine/gradients.hpp"
#include "core/refine/nlopt_detail.hpp"

namespace safetymap {
namespace {

constexpr double kProjectionTol = 1e-12;  // m and rad: the Newton projection's own target

/// [p_WE - p_target; log(R_target^T R_WE)].
Vec6 pose_error(const Pose& X_WE, const Pose& target) {
  Vec6 e;
  e << X_WE.p - target.p, rotation_error(target.R, X_WE.R);
  return e;
}

/// d pose_error / dq from the tip Jacobian (rows [v; w]).
void pose_error_jacobian(const Workspace& ws, const Vec3& e_R, Mat6X& J_e) {
  J_e.resize(6, ws.J_WE.cols());
  J_e.topRows<3>() = ws.J_WE.topRows<3>();
  J_e.bottomRows<3>() =
      inverse_right_jacobian(e_R) * ws.X_WE.R.transpose() * ws.J_WE.bottomRows<3>();
}

bool within(const Model& model, const VecX& q) {
  for (int i = 0; i < model.dof(); ++i) {
    if (q[i] < model.dof_at(i).lower || q[i] > model.dof_at(i).upper) return false;
  }
  return true;
}

/// Objective, constraints and the best feasible point of the local searches.
class SelfMotionSearch {
 public:
  SelfMotionSearch(const Model& model, const MassReductionRequest& request, const Vec3& u,
                   const Pose& target, const MassReductionOptions& options)
      : model_(model),
        request_(request),
        u_(u),
        target_(target),
        options_(options),
        ws_(model),
        gws_(model),
        q_(model.dof()) {}

  /// Inverse mass s = 1 / m_u at P (map formula) and m_u; compute_dynamics at q.
  double inverse_mass(const VecX& q, double* mass_kg = nullptr) {
    compute_dynamics(model_, ws_, q);
    const Mat6 K_pseudo_P = shift_pseudo_kinetic_energy(ws_.K_pseudo, ws_.X_WE.R * request_.p_EP);
    if (mass_kg) *mass_kg = reflected_mass(K_pseudo_P, u_).mass_kg;
    return u_.dot(K_pseudo_P.topLeftCorner<3, 3>() * u_);
  }

  /// One SLSQP (or COBYLA) run from q_start; returns the best feasible point seen.
  std::optional<VecX> run(const VecX& q_start, int& evaluations) {
    const int n = model_.dof();
    std::vector<double> x(q_start.data(), q_start.data() + n);
    const VecX lo_v = model_.lower_limits(), hi_v = model_.upper_limits();
    nlopt::opt opt(detail::nlopt_algorithm(options_.algorithm), static_cast<unsigned>(n));
    opt.set_lower_bounds(std::vector<double>(lo_v.data(), lo_v.data() + n));
    opt.set_upper_bounds(std::vector<double>(hi_v.data(), hi_v.data() + n));
    opt.set_max_objective(objective_cb, this);  // maximise s = minimise m_u
    opt.add_equality_mconstraint(pose_cb, this, std::vector<double>(6, 1e-11));
    opt.set_xtol_rel(1e-10);
    opt.set_ftol_rel(1e-12);
    opt.set_maxeval(options_.max_evaluations);
    if (!detail::uses_gradient(options_.algorithm)) {
      opt.set_initial_step(std::vector<double>(static_cast<std::size_t>(n), 0.02));
    }
    x_.assign(static_cast<std::size_t>(n), 0.0);
    cached_ = false;
    best_.reset();
    run_evaluations_ = 0;
    double f = 0.0;
    try {
      opt.optimize(x, f);
    } catch (const std::exception&) {
      // Round-off limits, a forced stop or a failure: keep the best point seen.
    }
    evaluations += run_evaluations_;
    if (options_.cancel && options_.cancel->load()) throw Cancelled();
    if (best_) return best_;
    return VecX(Eigen::Map<const VecX>(x.data(), n));
  }

 private:
  void evaluate(const double* x, bool need_gradient) {
    const int n = model_.dof();
    if (cached_ && (cached_gradient_ || !need_gradient) &&
        std::memcmp(x_.data(), x, sizeof(double) * x_.size()) == 0) {
      return;
    }
    std::copy(x, x + n, x_.begin());
    cached_ = true;
    cached_gradient_ = need_gradient;
    for (int i = 0; i < n; ++i) {
      q_[i] = std::clamp(x[i], model_.dof_at(i).lower, model_.dof_at(i).upper);
    }
    s_ = inverse_mass(q_);
    e_ = pose_error(ws_.X_WE, target_);
    if (need_gradient) {
      reflected_mass_gradient(model_, ws_, gws_, request_.p_EP, u_, gradient_);
      pose_error_jacobian(ws_, e_.tail<3>(), J_e_);
    }
  }

  static double objective_cb(unsigned n, const double* x, double* grad, void* data) {
    auto* self = static_cast<SelfMotionSearch*>(data);
    if (self->options_.cancel && self->options_.cancel->load()) throw nlopt::forced_stop();
    self->evaluate(x, grad != nullptr);
    if (grad)
      std::copy(self->gradient_.d_inverse_mass.data(), self->gradient_.d_inverse_mass.data() + n,
                grad);
    ++self->run_evaluations_;
    if (self->e_.head<3>().norm() <= self->options_.position_tolerance_m &&
        self->e_.tail<3>().norm() <= self->options_.orientation_tolerance_rad &&
        (!self->best_ || self->s_ > self->best_s_)) {
      self->best_ = self->q_;
      self->best_s_ = self->s_;
    }
    return self->s_;
  }

  static void pose_cb(unsigned m, double* c, unsigned n, const double* x, double* grad,
                      void* data) {
    SM_DEMAND(m == 6);
    auto* self = static_cast<SelfMotionSearch*>(data);
    self->evaluate(x, grad != nullptr);
    for (unsigned i = 0; i < m; ++i) {
      c[i] = self->e_[i];
      if (grad) {
        for (unsigned j = 0; j < n; ++j) grad[i * n + j] = self->J_e_(i, j);
      }
    }
  }

  const Model& model_;
  const MassReductionRequest& request_;
  Vec3 u_;
  Pose target_;
  const MassReductionOptions& options_;
  Workspace ws_;
  GradientWorkspace gws_;
  MassGradient gradient_;
  Mat6X J_e_;
  std::vector<double> x_;
  bool cached_ = false, cached_gradient_ = false;
  VecX q_;
  double s_ = 0.0;
  Vec6 e_ = Vec6::Zero();
  std::optional<VecX> best_;
  double best_s_ = 0.0;
  int run_evaluations_ = 0;
};

void check_request(const Model& model, const MassReductionRequest& request,
                   const MassReductionOptions& options) {
  if (model.dof() <= 6) {
    throw NotApplicable("no redundancy: '" + model.name() + "' has " + std::to_string(model.dof()) +
                        " joints, so a tool pose leaves no self-motion to lower the reflected "
                        "mass (more than 6 are needed)");
  }
  model.check_configuration_in_limits(request.q0, "q0");
  if (!request.p_EP.allFinite()) throw InvalidInput("p_EP (point of interest) is not finite");
  body_region(request.region);  // throws InvalidInput listing the valid names
  auto positive = [](double v, const char* field) {
    if (!std::isfinite(v) || v <= 0.0) {
      throw InvalidInput(std::string(field) + " = " + format_number(v) +
                         " must be positive and finite");
    }
  };
  positive(options.position_tolerance_m, "position_tolerance_m");
  positive(options.orientation_tolerance_rad, "orientation_tolerance_rad");
  positive(options.trace_step_rad, "trace_step_rad");
  if (options.trace_steps < 0) throw InvalidInput("trace_steps must be >= 0");
  if (options.starts < 0) throw InvalidInput("starts must be >= 0");
  if (options.max_evaluations < 1) throw InvalidInput("max_evaluations must be >= 1");
  if (options.algorithm != RefineAlgorithm::kSlsqp &&
      options.algorithm != RefineAlgorithm::kCobyla) {
    throw InvalidInput(std::string("algorithm = ") + to_string(options.algorithm) +
                       " has no equality constraints; use slsqp or cobyla");
  }
}

}  // namespace

bool project_to_pose(const Model& model, Workspace& ws, const Pose& X_WE_target, VecX& q,
                     int iterations) {
  Mat6X J_e(6, model.dof());
  for (int it = 0; it <= iterations; ++it) {
    forward_kinematics(model, ws, q);
    const Vec6 e = pose_error(ws.X_WE, X_WE_target);
    if (e.head<3>().norm() <= kProjectionTol && e.tail<3>().norm() <= kProjectionTol) return true;
    if (it == iterations) break;
    tip_jacobian(model, ws);
    pose_error_jacobian(ws, e.tail<3>(), J_e);
    // Minimum-norm damped step dq = -J^T (J J^T + lambda^2 I)^-1 e.
    const Mat6 A = J_e * J_e.transpose() + 1e-12 * Mat6::Identity();
    const VecX dq = -J_e.transpose() * A.ldlt().solve(e);
    for (int i = 0; i < model.dof(); ++i) {
      q[i] = std::clamp(q[i] + dq[i], model.dof_at(i).lower, model.dof_at(i).upper);
    }
  }
  return false;
}

MassReduction minimize_reflected_mass(const Model& model, const MassReductionRequest& request,
                                      const MassReductionOptions& options) {
  check_request(model, request, options);
  const Vec3 u = unit_direction(request.u, "u");
  const int n = model.dof();
  Workspace ws(model);
  forward_kinematics(model, ws, request.q0);
  const Pose target = ws.X_WE;
  SelfMotionSearch search(model, request, u, target, options);

  MassReduction out;
  out.q = request.q0;
  double best_s = search.inverse_mass(request.q0, &out.mass_before_kg);
  out.mass_after_kg = out.mass_before_kg;
  auto cancelled = [&] { return options.cancel && options.cancel->load(); };

  // Accepts q (after a tightening projection) if it keeps the pose and lowers m_u.
  auto consider = [&](VecX q) {
    VecX projected = q;
    if (project_to_pose(model, ws, target, projected) && within(model, projected)) q = projected;
    forward_kinematics(model, ws, q);
    const Vec6 e = pose_error(ws.X_WE, target);
    if (e.head<3>().norm() > options.position_tolerance_m ||
        e.tail<3>().norm() > options.orientation_tolerance_rad || !within(model, q)) {
      return;
    }
    double mass = 0.0;
    const double s = search.inverse_mass(q, &mass);
    if (mass < out.mass_after_kg || (mass == out.mass_after_kg && s > best_s)) {
      out.q = q;
      out.mass_after_kg = mass;
      best_s = s;
    }
  };

  // 1. Trace the self-motion from q0 along +-each null-space direction of the pose Jacobian, in
  // steps of trace_step_rad projected back onto the pose, until a joint limit, a loop closure
  // or trace_steps. Local maxima of s along each curve seed the local searches.
  struct Traced {
    VecX q;
    double s;
  };
  std::vector<Traced> seeds;
  Mat6X J_e(6, n);
  auto null_space = [&](const VecX& q) {
    forward_kinematics(model, ws, q);
    tip_jacobian(model, ws);
    pose_error_jacobian(ws, pose_error(ws.X_WE, target).tail<3>(), J_e);
    const Eigen::JacobiSVD<MatX> svd(J_e, Eigen::ComputeFullV);
    return MatX(svd.matrixV().rightCols(n - 6));
  };
  if (options.trace_steps > 0) {
    const MatX N0 = null_space(request.q0);
    for (int c = 0; c < 2 * N0.cols(); ++c) {
      std::vector<Traced> curve{{request.q0, search.inverse_mass(request.q0)}};
      VecX z = (c % 2 == 0 ? 1.0 : -1.0) * N0.col(c / 2);
      VecX q = request.q0;
      for (int step = 0; step < options.trace_steps; ++step) {
        if (cancelled()) throw Cancelled();
        const MatX N = null_space(q);
        VecX z_next = N * (N.transpose() * z);  // keeps the tracing direction continuous
        if (z_next.norm() < 1e-9) break;
        z = z_next.normalized();
        VecX q_next = q + options.trace_step_rad * z;
        for (int i = 0; i < n; ++i) {
          q_next[i] = std::clamp(q_next[i], model.dof_at(i).lower, model.dof_at(i).upper);
        }
        if (!project_to_pose(model, ws, target, q_next)) break;
        if ((q_next - q).norm() < 0.25 * options.trace_step_rad) break;  // stuck at a limit
        q = q_next;
        curve.push_back({q, search.inverse_mass(q)});
        ++out.traced_points;
        if (step > 2 && (q - request.q0).norm() < options.trace_step_rad) break;  // loop closed
      }
      for (std::size_t i = 1; i < curve.size(); ++i) {
        const bool left = curve[i].s >= curve[i - 1].s;
        const bool right = i + 1 == curve.size() || curve[i].s >= curve[i + 1].s;
        if (left && right) seeds.push_back(curve[i]);
      }
    }
  }
  for (const Traced& t : seeds) consider(t.q);
  std::stable_sort(seeds.begin(), seeds.end(),
                   [](const Traced& a, const Traced& b) { return a.s > b.s; });

  // 2. Local searches from q0 and the best seeds.
  std::vector<VecX> starts{request.q0};
  for (std::size_t i = 0; i < seeds.size() && static_cast<int>(starts.size()) <= options.starts;
       ++i) {
    starts.push_back(seeds[i].q);
  }
  for (const VecX& start : starts) {
    const std::optional<VecX> found = search.run(start, out.evaluations);
    if (found) consider(*found);
  }

  forward_kinematics(model, ws, out.q);
  const Vec6 e = pose_error(ws.X_WE, target);
  out.position_error_m = e.head<3>().norm();
  out.orientation_error_rad = e.tail<3>().norm();
  out.safe_before = safe_velocity(out.mass_before_kg, request.region, request.contact);
  out.safe_after = safe_velocity(out.mass_after_kg, request.region, request.contact);
  out.safe_velocity_gain_mps = out.safe_after.v_max_m_per_s - out.safe_before.v_max_m_per_s;
  return out;
}

}  // namespace safetymap
