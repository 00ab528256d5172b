#include "engine/whole_arm.hpp"

#include <cmath>
#include <limits>

#include "core/common/error.hpp"
#include "core/dynamics/dynamics.hpp"
#include "engine/query.hpp"
#include "engine/trajectory.hpp"

namespace safetymap::engine {
namespace {

// check_regions with the field in front of its message.
void check_regions_of(const std::vector<std::string>& regions, const std::string& field) {
  try {
    check_regions(IsoOptions{regions, ContactType::kTransient});
  } catch (const InvalidInput& e) {
    throw InvalidInput(field + ": " + e.what());
  }
}

// In-place Cholesky factor (lower) of the symmetric positive definite A; false otherwise.
bool cholesky_in_place(MatX& A) {
  const Eigen::Index n = A.rows();
  for (Eigen::Index j = 0; j < n; ++j) {
    double d = A(j, j);
    for (Eigen::Index k = 0; k < j; ++k) d -= A(j, k) * A(j, k);
    if (!(d > 0.0) || !std::isfinite(d)) return false;
    const double l = std::sqrt(d);
    A(j, j) = l;
    for (Eigen::Index i = j + 1; i < n; ++i) {
      double s = A(i, j);
      for (Eigen::Index k = 0; k < j; ++k) s -= A(i, k) * A(j, k);
      A(i, j) = s / l;
    }
  }
  return true;
}

// The linear rows of the Jacobian of a point at p_W on body `body`: later joints' columns zero.
void point_rows(const Model& model, const Workspace& ws, int body, const Vec3& p_W, Mat3X& J_v) {
  for (int i = 0; i < model.dof(); ++i) {
    if (i > body) {
      J_v.col(i).setZero();
    } else if (model.dof_at(i).type == JointType::kRevolute) {
      J_v.col(i) = ws.a_WJ.col(i).cross(p_W - ws.p_WJ.col(i));
    } else {
      J_v.col(i) = ws.a_WJ.col(i);
    }
  }
}

}  // namespace

void check_link_regions(const Model& model) {
  for (const auto& [link, regions] : model.links().regions) {
    check_regions_of(regions, "link_regions['" + link + "']");
  }
}

LinkScratch::LinkScratch(int dof) {
  M_star.setZero(dof, dof);
  CJ.setZero(6, dof);
  J_v.setZero(3, dof);
  w.setZero(dof);
}

LinkPointPlan plan_link_points(
    const Model& model, const std::vector<std::string>& default_regions,
    const std::map<std::string, std::vector<std::string>>& link_regions) {
  const LinkGeometry& links = model.links();
  for (const UnreadMesh& mesh : links.unread_meshes) {
    bool has_capsule = false;
    for (const LinkShape& s : links.shapes) {
      has_capsule = has_capsule || (s.link == mesh.link && s.kind == LinkShapeKind::kCapsule);
    }
    if (!has_capsule) throw NotApplicable(unread_mesh_message(mesh));
  }
  LinkPointPlan plan;
  plan.points = link_checked_points(links.shapes);
  if (plan.points.size() > kMaxLinkCheckedPoints) {
    throw InvalidInput("the robot's link shapes give " + std::to_string(plan.points.size()) +
                       " checked points, more than the limit " +
                       std::to_string(kMaxLinkCheckedPoints) + " (kMaxLinkCheckedPoints)");
  }
  check_regions_of(default_regions, "regions");
  for (const auto& [link, regions] : links.regions) {
    check_regions_of(regions, "link_regions['" + link + "'] (the robot's)");
  }
  for (const auto& [link, regions] : link_regions) {
    const std::string field = "link_regions['" + link + "']";
    bool has_shape = false;
    for (const LinkShape& s : links.shapes) has_shape = has_shape || s.link == link;
    if (!has_shape) {
      std::vector<std::string> shaped;
      for (const LinkShape& s : links.shapes) {
        if (shaped.empty() || shaped.back() != s.link) shaped.push_back(s.link);
      }
      std::string names;
      for (const std::string& n : shaped) names += (names.empty() ? "'" : ", '") + n + "'";
      throw InvalidInput(
          field + ": link '" + link + "' has no shape of the robot" +
          (names.empty() ? std::string(" (the robot has none)") : "; links with shapes: " + names));
    }
    if (regions.empty()) throw InvalidInput(field + ": no region given");
    check_regions_of(regions, field);
  }
  plan.region_sets.push_back(compared_regions(default_regions, std::nullopt));
  plan.region_set_from_link.push_back(false);
  std::map<std::string, int> set_of_link;
  for (const LinkCheckedPoint& p : plan.points) {
    const std::string& link = links.shapes[static_cast<std::size_t>(p.shape)].link;
    plan.point_links.push_back(link);
    auto known = set_of_link.find(link);
    if (known == set_of_link.end()) {
      const std::vector<std::string>* regions = nullptr;
      if (const auto r = link_regions.find(link); r != link_regions.end()) {
        regions = &r->second;
      } else if (const auto s = links.regions.find(link); s != links.regions.end()) {
        regions = &s->second;
      }
      int set = 0;
      if (regions) {
        set = static_cast<int>(plan.region_sets.size());
        plan.region_sets.push_back(compared_regions(*regions, std::nullopt));
        plan.region_set_from_link.push_back(true);
      } else if (default_regions.empty()) {
        throw InvalidInput("link '" + link +
                           "' has no body region: give the request's default regions or the "
                           "link's own (--link-region " +
                           link + "=REGION)");
      }
      known = set_of_link.emplace(link, set).first;
    }
    plan.region_set.push_back(known->second);
  }
  return plan;
}

void link_points_after_dynamics(const Model& model, const Workspace& ws, const LinkPointPlan& plan,
                                const std::optional<Payload>& payload, ContactType contact,
                                const Eigen::Ref<const VecX>& qd, LinkPointsAtState& out) {
  const int n = model.dof();
  LinkScratch& s = out.scratch;
  if (s.M_star.rows() != n) s = LinkScratch(n);
  s.M_star = ws.M;
  if (payload) {
    s.CJ.noalias() = payload_spatial_inertia(*payload, ws.X_WE.R) * ws.J_WE;
    s.M_star.noalias() += ws.J_WE.transpose() * s.CJ;
  }
  if (!cholesky_in_place(s.M_star)) {
    throw NotApplicable("the joint-space inertia of '" + model.name() +
                        "' (with the payload) is not positive definite here");
  }
  out.points.resize(plan.points.size());
  out.max_ratio = 0.0;
  out.limiting.reset();
  out.centres_still = 0;
  for (std::size_t k = 0; k < plan.points.size(); ++k) {
    const LinkCheckedPoint& point = plan.points[k];
    LinkPointSpeed& r = out.points[k];
    r = LinkPointSpeed{};
    const Pose& X_WB = ws.X_WB[static_cast<std::size_t>(point.body)];
    Vec3 p_W = X_WB.apply(point.p_B);
    point_rows(model, ws, point.body, p_W, s.J_v);
    Vec3 v = s.J_v * qd;
    if (point.offset_m > 0.0) {
      const double centre_speed = v.norm();
      if (!(centre_speed > kNoMotionSpeedMps) || !std::isfinite(centre_speed)) {
        r.position_m = p_W;
        r.speed_mps = centre_speed;
        r.centre_still = std::isfinite(centre_speed);
        out.centres_still += r.centre_still ? 1 : 0;
        continue;
      }
      p_W += (point.offset_m / centre_speed) * v;
      point_rows(model, ws, point.body, p_W, s.J_v);
      v = s.J_v * qd;
    }
    r.position_m = p_W;
    r.speed_mps = v.norm();
    if (!(r.speed_mps > kNoMotionSpeedMps) || !std::isfinite(r.speed_mps)) continue;
    const Vec3 u = v / r.speed_mps;
    r.u = u;
    // m_u = 1 / (u^T J_v M*^-1 J_v^T u) = 1 / |L^-1 J_v^T u|^2.
    s.w.noalias() = s.J_v.transpose() * u;
    s.M_star.triangularView<Eigen::Lower>().solveInPlace(s.w);
    const double denominator = s.w.squaredNorm();
    r.mass = denominator > 0.0 ? ReflectedMass{1.0 / denominator, true}
                               : ReflectedMass{std::numeric_limits<double>::infinity(), false};
    const std::vector<std::string>& regions =
        plan.region_sets[static_cast<std::size_t>(plan.region_set[k])];
    for (std::size_t g = 0; g < regions.size(); ++g) {
      const SafeVelocity limit =
          point_safe_velocity(r.mass->mass_kg, regions[g], contact, std::nullopt);
      if (!r.permitted_mps || limit.v_max_m_per_s < *r.permitted_mps) {
        r.permitted_mps = limit.v_max_m_per_s;
        r.region = static_cast<int>(g);
        r.binding = limit.binding;
      }
    }
    if (!r.permitted_mps) continue;
    r.ratio = *r.permitted_mps > 0.0 ? r.speed_mps / *r.permitted_mps
                                     : std::numeric_limits<double>::infinity();
    if (!out.limiting || r.ratio > out.max_ratio) {
      out.max_ratio = r.ratio;
      out.limiting = static_cast<int>(k);
    }
  }
}

void link_points_at(const Model& model, Workspace& ws, const LinkPointPlan& plan,
                    const std::optional<Payload>& payload, ContactType contact,
                    const Eigen::Ref<const VecX>& q, const Eigen::Ref<const VecX>& qd,
                    LinkPointsAtState& out, const char* q_field, const char* qd_field) {
  model.check_configuration_in_limits(q, q_field);
  model.check_configuration(qd, qd_field);
  forward_kinematics(model, ws, q);
  tip_jacobian(model, ws);
  mass_matrix(model, ws);
  link_points_after_dynamics(model, ws, plan, payload, contact, qd, out);
}

std::string centre_still_warning(int count) {
  return std::to_string(count) +
         (count == 1 ? " sphere centre or capsule end does"
                     : " sphere centres or capsule ends do") +
         " not move and " + (count == 1 ? "is" : "are") +
         " not compared; the surface around a still centre still moves at |omega| r while the "
         "link turns about it (docs/physics.md, section 11)";
}

}  // namespace safetymap::engine
