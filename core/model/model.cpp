#include "core/model/model.hpp"

#include <cmath>
#include <limits>

#include "core/common/error.hpp"

namespace safetymap {
namespace {

bool all_finite(const Pose& X) {
  return X.R.allFinite() && X.p.allFinite();
}

void check_dof(const Dof& d) {
  const std::string who = "joint '" + d.joint_name + "'";
  if (!all_finite(d.X_parent_joint)) throw InvalidInput(who + ": origin has a non-finite value");
  if (!d.axis.allFinite() || std::abs(d.axis.norm() - 1.0) > 1e-9) {
    throw InvalidInput(who + ": axis must be a finite unit vector");
  }
  if (std::isnan(d.lower) || std::isnan(d.upper) || d.lower > d.upper) {
    throw InvalidInput(who + ": limits lower = " + format_number(d.lower) +
                       ", upper = " + format_number(d.upper) + " are not an interval");
  }
  const bool missing = d.missing_velocity_limit != MissingVelocityLimit::kNone;
  if (missing ? d.velocity_limit != 0.0
              : !std::isfinite(d.velocity_limit) || d.velocity_limit <= 0.0) {
    throw InvalidInput(who + ": velocity limit " + format_number(d.velocity_limit) +
                       " must be positive and finite");
  }
  if (!std::isfinite(d.acceleration_limit) || d.acceleration_limit < 0.0) {
    throw InvalidInput(who + ": acceleration limit " + format_number(d.acceleration_limit) +
                       " must be positive and finite (or 0: none)");
  }
  if (!std::isfinite(d.armature) || d.armature < 0.0) {
    throw InvalidInput(who + ": armature " + format_number(d.armature) +
                       " must be non-negative and finite");
  }
  if (!std::isfinite(d.body.mass_kg) || d.body.mass_kg < 0.0 || !d.body.p_BCm.allFinite() ||
      !d.body.I_Cm_B.allFinite()) {
    throw InvalidInput(who + ": body inertia of link '" + d.child_link + "' is not finite");
  }
}

}  // namespace

Model::Model(std::string name, std::string base_link, std::string tip_link, std::vector<Dof> dofs,
             Pose X_last_tip, std::vector<std::string> warnings, LinkGeometry links)
    : name_(std::move(name)),
      base_link_(std::move(base_link)),
      tip_link_(std::move(tip_link)),
      dofs_(std::move(dofs)),
      X_last_tip_(X_last_tip),
      warnings_(std::move(warnings)),
      links_(std::move(links)) {
  if (dofs_.empty()) {
    throw InvalidInput("no movable joint between base link '" + base_link_ + "' and tip link '" +
                       tip_link_ + "'");
  }
  for (const Dof& d : dofs_) check_dof(d);
  for (const Dof& d : dofs_) {
    int axis = 0;
    for (int k = 0; k < 3; ++k) {
      const double a = d.axis[k];
      if ((a == 1.0 || a == -1.0) && d.axis[(k + 1) % 3] == 0.0 && d.axis[(k + 2) % 3] == 0.0) {
        axis = a > 0.0 ? k + 1 : -(k + 1);
      }
    }
    coordinate_axes_.push_back(axis);
  }
  if (!all_finite(X_last_tip_)) throw InvalidInput("tip transform has a non-finite value");
  for (const LinkShape& shape : links_.shapes) {
    if (shape.body < 0 || shape.body >= dof()) {
      throw InvalidInput("link '" + shape.link + "': shape " + shape.name + " is on body " +
                         std::to_string(shape.body) + " of a chain of " + std::to_string(dof()) +
                         " bodies");
    }
  }
}

std::vector<std::string> Model::joint_names() const {
  std::vector<std::string> names;
  names.reserve(dofs_.size());
  for (const Dof& d : dofs_) names.push_back(d.joint_name);
  return names;
}

VecX Model::lower_limits() const {
  VecX v(dof());
  for (int i = 0; i < dof(); ++i) v[i] = dof_at(i).lower;
  return v;
}

VecX Model::upper_limits() const {
  VecX v(dof());
  for (int i = 0; i < dof(); ++i) v[i] = dof_at(i).upper;
  return v;
}

VecX Model::velocity_limits() const {
  check_velocity_limits();
  VecX v(dof());
  for (int i = 0; i < dof(); ++i) v[i] = dof_at(i).velocity_limit;
  return v;
}

VecX Model::acceleration_limits() const {
  VecX a(dof());
  for (int i = 0; i < dof(); ++i) {
    const double limit = dof_at(i).acceleration_limit;
    a[i] = limit > 0.0 ? limit : std::numeric_limits<double>::quiet_NaN();
  }
  return a;
}

void Model::check_velocity_limits() const {
  std::string missing;
  int count = 0;
  for (const Dof& d : dofs_) {
    if (d.missing_velocity_limit == MissingVelocityLimit::kNone) continue;
    missing += std::string(count++ ? ", '" : "'") + d.joint_name +
               (d.missing_velocity_limit == MissingVelocityLimit::kNoLimitElement
                    ? "' (no <limit> element)"
                : d.missing_velocity_limit == MissingVelocityLimit::kNoVelocityAttribute
                    ? "' (<limit> without velocity)"
                    : "' (<limit velocity=\"0\">)");
  }
  if (count == 0) return;
  throw InvalidInput("velocity limits are needed here, but " + std::to_string(count) +
                     (count == 1 ? " joint has" : " joints have") + " none: " + missing +
                     "; give one per joint with --velocity-limit JOINT=V (rad/s, m/s if "
                     "prismatic; velocity_limit_radps of the API's joint overrides)");
}

void Model::check_configuration_in_limits(const Eigen::Ref<const VecX>& q,
                                          const char* field) const {
  check_configuration(q, field);
  for (int i = 0; i < dof(); ++i) {
    const Dof& d = dof_at(i);
    if (d.continuous || (q[i] >= d.lower && q[i] <= d.upper)) continue;
    throw InvalidInput(
        std::string(field) + "[" + std::to_string(i) + "] = " + format_number(q[i]) +
        " is outside the limits [" + format_number(d.lower) + ", " + format_number(d.upper) + "] " +
        (d.type == JointType::kPrismatic ? "m" : "rad") + " of joint '" + d.joint_name + "'");
  }
}

void Model::check_configuration(const Eigen::Ref<const VecX>& q, const char* field) const {
  if (q.size() != dof()) {
    throw InvalidInput(std::string(field) + " has " + std::to_string(q.size()) +
                       " values but the robot has " + std::to_string(dof()) + " joints");
  }
  for (int i = 0; i < dof(); ++i) {
    if (!std::isfinite(q[i])) {
      throw InvalidInput(std::string(field) + "[" + std::to_string(i) + "] (joint '" +
                         dof_at(i).joint_name + "') = " + format_number(q[i]) + " is not finite");
    }
  }
}

}  // namespace safetymap
