#include "engine/query.hpp"

#include <algorithm>

#include "core/common/error.hpp"
#include "engine/names.hpp"

namespace safetymap::engine {
namespace {

constexpr std::string_view kQueryMethods = "exact, schur, rotation_locked or point_mass";

}  // namespace

InspectResult inspect(const Model& model, Workspace& ws, const Eigen::Ref<const VecX>& q,
                      const Vec3& p_EP, const std::optional<Vec3>& u) {
  if (!p_EP.allFinite()) throw InvalidInput("point has a non-finite coordinate");
  std::optional<Vec3> unit;
  if (u) unit = unit_direction(*u, "u");
  model.check_configuration_in_limits(q);
  InspectResult out;
  forward_kinematics(model, ws, q);
  tip_jacobian(model, ws);
  mass_matrix(model, ws);
  out.dof = model.dof();
  out.X_WE = ws.X_WE;
  out.J_WE = ws.J_WE;
  out.M = ws.M;
  try {
    pseudo_kinetic_energy(model, ws);
  } catch (const NotApplicable& e) {
    out.dynamics_not_applicable = e.what();
    return out;
  }
  out.K_pseudo = ws.K_pseudo;
  if (unit) {
    out.reflected =
        reflected_mass(shift_pseudo_kinetic_energy(ws.K_pseudo, ws.X_WE.R * p_EP), *unit);
  }
  return out;
}

void check_regions(const IsoOptions& iso) {
  for (std::size_t i = 0; i < iso.regions.size(); ++i) {
    body_region(iso.regions[i]);  // throws naming the value and listing the regions
    for (std::size_t j = 0; j < i; ++j) {
      if (iso.regions[j] == iso.regions[i]) {
        throw InvalidInput("regions[" + std::to_string(i) + "] = '" + iso.regions[i] +
                           "' repeats regions[" + std::to_string(j) + "]; give each region once");
      }
    }
  }
}

UpdateMethod parse_query_method(std::string_view name) {
  for (const UpdateMethod method : {UpdateMethod::kExact, UpdateMethod::kSchur,
                                    UpdateMethod::kRotationLocked, UpdateMethod::kPointMass}) {
    if (name == to_string(method)) return method;
  }
  if (name == to_string(UpdateMethod::kFromScratch)) {
    throw InvalidInput("method 'from_scratch' is a test reference, not a query method; use " +
                       std::string(kQueryMethods));
  }
  throw InvalidInput("method " + quoted_text(name.substr(0, 64)) + " is unknown; use " +
                     std::string(kQueryMethods));
}

std::vector<std::string> validate_query(const Model& model, const QueryRequest& request) {
  model.check_velocity_limits();
  unit_direction(request.u, "u");
  if (request.axis) unit_direction(*request.axis, "axis");
  std::vector<std::string> payload_warnings;
  if (request.payload) payload_warnings = validate_payload(*request.payload);
  for (std::size_t i = 0; i < request.points.size(); ++i) {
    validate_point(request.points[i], "points[" + std::to_string(i) + "]");
  }
  if (request.method == UpdateMethod::kFromScratch) {
    throw InvalidInput("method 'from_scratch' is a test reference, not a query method; use " +
                       std::string(kQueryMethods));
  }
  check_regions(request.iso);
  if (request.qd) {
    model.check_configuration(*request.qd, "qd");
    plan_link_points(model, request.iso.regions, request.link_regions);
  }
  if ((request.method == UpdateMethod::kSchur || request.method == UpdateMethod::kRotationLocked) &&
      model.dof() < 6) {
    throw NotApplicable(std::string(to_string(request.method)) + " needs n >= 6 joints; '" +
                        model.name() + "' has " + std::to_string(model.dof()));
  }
  return payload_warnings;
}

namespace {

VelocityResult unwrap(const VelocityResult& result) {
  if (result.status == VelocityStatus::kInvalidInput) throw InvalidInput(result.message);
  if (result.status == VelocityStatus::kNumericalFailure) throw NotApplicable(result.message);
  return result;
}

PointVelocities velocities_at(VelocitySolver& solver, const Mat6X& J_WP, const VecX& qd_max,
                              const Vec3& u, const std::optional<Vec3>& axis,
                              const VelocityResult* tip_omega_free) {
  PointVelocities out;
  out.modes = solver.all_modes(J_WP, qd_max, u, axis);
  unwrap(out.modes.omega_zero);
  unwrap(out.modes.omega_free);
  const VelocityResult& free_at_tip = tip_omega_free ? *tip_omega_free : out.modes.omega_free;
  out.lever_arm = unwrap(lever_arm(J_WP, free_at_tip, u));
  return out;
}

// The safe velocity of every region for the point's exact mass, against its omega_free.
void compare_with_regions(const IsoOptions& iso, const std::optional<PressureContact>& contact,
                          const ReflectedMass& mass, PointVelocities& v) {
  v.regions.clear();
  const double omega_free_mps = v.modes.omega_free.velocity_mps;
  for (const std::string& region : compared_regions(iso.regions, contact)) {
    RegionVelocity r{region, point_safe_velocity(mass.mass_kg, region, iso.contact, contact), 0.0,
                     false};
    r.allowed_velocity_mps = std::min(omega_free_mps, r.limit.v_max_m_per_s);
    r.robot_faster = omega_free_mps > r.limit.v_max_m_per_s;
    v.regions.push_back(std::move(r));
  }
}

}  // namespace

QueryResult query(const Model& model, Workspace& ws, VelocitySolver& solver,
                  const Eigen::Ref<const VecX>& q, const QueryRequest& request) {
  const Vec3 u = unit_direction(request.u, "u");
  std::optional<Vec3> axis;
  if (request.axis) axis = unit_direction(*request.axis, "axis");
  model.check_configuration_in_limits(q);
  compute_dynamics(model, ws, q);

  QueryResult out;
  Mat6 K_pseudo_star = ws.K_pseudo;
  if (request.payload) {
    K_pseudo_star = exact_update(ws.K_pseudo, payload_spatial_inertia(*request.payload, ws.X_WE.R));
    out.method = payload_tip_mass(ws.K_pseudo, K_pseudo_star, model.dof(), *request.payload,
                                  ws.X_WE.R, u, request.method);
  } else {
    out.method.method = request.method;
    out.method.exact_mass = out.method.method_mass = reflected_mass(ws.K_pseudo, u);
  }
  out.tip_mass = out.method.exact_mass;  // reflected_mass(K_pseudo_star, u)

  const VecX qd_max = model.velocity_limits();
  out.tip = velocities_at(solver, ws.J_WE, qd_max, u, axis, nullptr);
  Mat6X J_WP(6, model.dof());
  for (const PointOfInterest& poi : request.points) {
    out.point_mass.push_back(
        reflected_mass(shift_pseudo_kinetic_energy(K_pseudo_star, ws.X_WE.R * poi.p_EP), u));
    point_jacobian(ws, poi.p_EP, J_WP);
    out.points.push_back(velocities_at(solver, J_WP, qd_max, u, axis, &out.tip.modes.omega_free));
  }
  if (request.payload && request.payload->shape) {
    LeadingPointResult& leading = out.leading.emplace();
    leading.p_EP = leading_point(*request.payload->shape, ws.X_WE.R, u);
    leading.mass =
        reflected_mass(shift_pseudo_kinetic_energy(K_pseudo_star, ws.X_WE.R * leading.p_EP), u);
    point_jacobian(ws, leading.p_EP, J_WP);
    leading.velocities = velocities_at(solver, J_WP, qd_max, u, axis, &out.tip.modes.omega_free);
    compare_with_regions(request.iso, request.payload->leading_contact, leading.mass,
                         leading.velocities);
  }
  compare_with_regions(request.iso, std::nullopt, out.tip_mass, out.tip);
  for (std::size_t p = 0; p < out.points.size(); ++p) {
    compare_with_regions(request.iso, request.points[p].contact, out.point_mass[p], out.points[p]);
  }
  if (request.qd) {
    const LinkPointPlan plan = plan_link_points(model, request.iso.regions, request.link_regions);
    LinkPointsAtState state;
    link_points_after_dynamics(model, ws, plan, request.payload, request.iso.contact, *request.qd,
                               state);
    out.links.reserve(plan.points.size());
    for (std::size_t k = 0; k < plan.points.size(); ++k) {
      const LinkPointSpeed& figures = state.points[k];
      const std::vector<std::string>& regions =
          plan.region_sets[static_cast<std::size_t>(plan.region_set[k])];
      out.links.push_back(
          {plan.point_links[k], plan.points[k].name,
           figures.region >= 0 ? regions[static_cast<std::size_t>(figures.region)] : std::string(),
           figures});
    }
    if (state.limiting) out.limiting = static_cast<std::size_t>(*state.limiting);
    if (plan.points.empty()) {
      out.link_warnings.push_back(
          "qd: the robot has no link shapes, so no point of its links is checked; register it "
          "with --link-capsule LINK=RADIUS or URDF <collision> boxes, cylinders or spheres");
    }
    if (state.centres_still > 0) {
      out.link_warnings.push_back(centre_still_warning(state.centres_still));
    }
  }
  return out;
}

}  // namespace safetymap::engine
