#include "core/model/urdf_loader.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>
#include <sstream>
#include <string_view>

#include <console_bridge/console.h>
#include <urdf_parser/urdf_parser.h>
#include <Eigen/Eigenvalues>

#include "core/common/error.hpp"
#include "core/common/utf8.hpp"

namespace safetymap {
namespace {

// Collects urdfdom's console_bridge messages so that parse errors reach the caller.
class CapturingHandler : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    std::string& out = level >= console_bridge::CONSOLE_BRIDGE_LOG_ERROR ? errors : warnings;
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_WARN) {
      if (!out.empty()) out += "; ";
      out += text;
    }
  }
  std::string errors;
  std::string warnings;
};

// urdfdom logs some errors (e.g. a mass of "nan") and still returns a model with that element
// zeroed; any logged error therefore fails the parse.
urdf::ModelInterfaceSharedPtr parse_capturing(const std::string& xml, std::string& errors) {
  static std::mutex console_mutex;  // console_bridge's handler is process-global
  std::lock_guard lock(console_mutex);
  CapturingHandler handler;
  console_bridge::OutputHandler* previous = console_bridge::getOutputHandler();
  console_bridge::useOutputHandler(&handler);
  urdf::ModelInterfaceSharedPtr model;
  try {
    model = urdf::parseURDF(xml);
  } catch (const std::exception& e) {
    handler.errors += e.what();
  }
  console_bridge::useOutputHandler(previous);
  errors = handler.errors;
  if (!model && errors.empty()) errors = "unknown error";
  return errors.empty() ? model : nullptr;
}

// Element nesting and counts of XML text, found without parsing it: TinyXML (under urdfdom)
// recurses once per nesting level, so a deep document must be refused before it gets there.
// Where the scan and the parser could disagree, the scan counts more.
struct XmlShape {
  std::size_t doctype_at = std::string::npos;  // byte of a <!DOCTYPE declaration
  int depth = 0;                               // deepest element nesting (the root element is 1)
  int links = 0;                               // <link> children of the root element
  int joints = 0;                              // <joint> children of the root element
  std::size_t xacro_at = std::string::npos;    // byte of the first <xacro:...> element
};

XmlShape xml_shape(const std::string& xml) {
  XmlShape shape;
  const std::size_t n = xml.size();
  std::size_t i = 0;
  int depth = 0;
  auto skip_past = [&](std::string_view end) {
    const std::size_t at = xml.find(end, i);
    i = at == std::string::npos ? n : at + end.size();
  };
  while ((i = xml.find('<', i)) != std::string::npos) {
    ++i;
    if (xml.compare(i, 3, "!--") == 0) {
      skip_past("-->");
    } else if (xml.compare(i, 8, "![CDATA[") == 0) {
      skip_past("]]>");
    } else if (i < n && (xml[i] == '!' || xml[i] == '?')) {
      if (xml.compare(i, 8, "!DOCTYPE") == 0 && shape.doctype_at == std::string::npos)
        shape.doctype_at = i - 1;
      skip_past(">");
    } else if (i < n && xml[i] == '/') {
      depth = std::max(0, depth - 1);
      skip_past(">");
    } else {
      const std::size_t name_start = i;
      while (i < n && !std::isspace(static_cast<unsigned char>(xml[i])) && xml[i] != '>' &&
             xml[i] != '/') {
        ++i;
      }
      const std::string_view name(xml.data() + name_start, i - name_start);
      shape.depth = std::max(shape.depth, ++depth);
      if (depth == 2 && name == "link") ++shape.links;
      if (depth == 2 && name == "joint") ++shape.joints;
      if (name.starts_with("xacro:") && shape.xacro_at == std::string::npos)
        shape.xacro_at = name_start - 1;
      char quote = 0;  // attribute values may hold '>'
      for (; i < n; ++i) {
        if (quote) {
          if (xml[i] == quote) quote = 0;
        } else if (xml[i] == '"' || xml[i] == '\'') {
          quote = xml[i];
        } else if (xml[i] == '>') {
          if (xml[i - 1] == '/') --depth;  // <name ... />
          ++i;
          break;
        }
      }
    }
  }
  return shape;
}

constexpr const char* kRunXacro =
    "run `xacro FILE > robot.urdf` first and give robot.urdf (xacro expands the macros, "
    "properties and ${...} expressions into a URDF)";

// A URDF that did not parse but carries xacro's marks: the byte of the first one, else npos.
std::size_t xacro_mark(const std::string& xml) {
  const std::size_t at = xml.find("xmlns:xacro");
  return at != std::string::npos ? at : xml.find("${");
}

// urdfdom refuses a <limit> without a velocity attribute, so that --velocity-limit could not
// rescue the joint: such a limit gets velocity="-0", which the loader reports as missing (and
// which no URDF writes for a real limit). Other text is returned unchanged.
std::string mark_missing_velocities(const std::string& xml) {
  std::string out;
  std::size_t copied = 0;
  std::size_t i = 0;
  const std::size_t n = xml.size();
  while ((i = xml.find('<', i)) != std::string::npos) {
    ++i;
    if (xml.compare(i, 3, "!--") == 0) {
      const std::size_t end = xml.find("-->", i);
      i = end == std::string::npos ? n : end + 3;
      continue;
    }
    if (xml.compare(i, 8, "![CDATA[") == 0) {
      const std::size_t end = xml.find("]]>", i);
      i = end == std::string::npos ? n : end + 3;
      continue;
    }
    if (xml.compare(i, 5, "limit") != 0 || i + 5 >= n ||
        !(std::isspace(static_cast<unsigned char>(xml[i + 5])) || xml[i + 5] == '/' ||
          xml[i + 5] == '>')) {
      continue;
    }
    const std::size_t name_end = i + 5;
    bool has_velocity = false;
    char quote = 0;
    std::size_t j = name_end;
    for (; j < n; ++j) {
      if (quote) {
        if (xml[j] == quote) quote = 0;
      } else if (xml[j] == '"' || xml[j] == '\'') {
        quote = xml[j];
      } else if (xml[j] == '>') {
        break;
      } else if (xml.compare(j, 8, "velocity") == 0 &&
                 std::isspace(static_cast<unsigned char>(xml[j - 1]))) {
        std::size_t k = j + 8;
        while (k < n && std::isspace(static_cast<unsigned char>(xml[k]))) ++k;
        if (k < n && xml[k] == '=') has_velocity = true;
      }
    }
    if (!has_velocity) {
      out.append(xml, copied, name_end - copied);
      out += " velocity=\"-0\"";
      copied = name_end;
    }
    i = j;
  }
  if (copied == 0) return xml;
  out.append(xml, copied, std::string::npos);
  return out;
}

// Refuses text over the limits before it is parsed.
void check_shape(const std::string& xml, const ModelLimits& limits) {
  check_urdf_text(xml);
  const XmlShape shape = xml_shape(xml);
  // A URDF needs no document type; its entities are how XML bombs (entity expansion) and
  // external entities (XXE) work, and the parser would only misread them.
  if (shape.doctype_at != std::string::npos) {
    throw InvalidInput("the URDF has a document type declaration (<!DOCTYPE ...> at byte " +
                       std::to_string(shape.doctype_at) +
                       "), which is refused: a URDF needs none, and its entities are how entity "
                       "expansion and external-entity (XXE) attacks work");
  }
  if (shape.xacro_at != std::string::npos) {
    throw InvalidInput("the URDF is a xacro file (a <xacro:...> element at byte " +
                       std::to_string(shape.xacro_at) + "): " + kRunXacro);
  }
  auto check = [](int value, int limit, const char* limit_name, const std::string& what) {
    if (value > limit) {
      throw UrdfLimitExceeded("the URDF " + what + ", more than the limit " + limit_name + " = " +
                                  std::to_string(limit),
                              limit_name);
    }
  };
  check(shape.depth, limits.max_xml_depth, "max_xml_depth",
        "nests elements " + std::to_string(shape.depth) + " deep");
  check(shape.links, limits.max_links, "max_links",
        "has " + std::to_string(shape.links) + " links");
  check(shape.joints, limits.max_joints, "max_joints",
        "has " + std::to_string(shape.joints) + " joints");
}

Pose to_pose(const urdf::Pose& pose) {
  Pose X;
  const Eigen::Quaterniond quat(pose.rotation.w, pose.rotation.x, pose.rotation.y, pose.rotation.z);
  X.R = quat.norm() > 0 ? quat.normalized().toRotationMatrix() : Mat3::Constant(NAN);
  X.p = Vec3(pose.position.x, pose.position.y, pose.position.z);
  return X;
}

std::string vec_text(const Vec3& v) {
  return "(" + format_number(v.x()) + ", " + format_number(v.y()) + ", " + format_number(v.z()) +
         ")";
}

std::string list_names(const std::vector<std::string>& names) {
  std::string out;
  const std::size_t shown = std::min<std::size_t>(names.size(), 20);
  for (std::size_t i = 0; i < shown; ++i) out += (i ? ", '" : "'") + names[i] + "'";
  if (names.size() > shown) out += ", ... (" + std::to_string(names.size()) + " in all)";
  return out;
}

// Validates a link's <inertial> and returns it in the link frame.
RigidInertia link_inertia(const urdf::Link& link, bool strict, std::vector<std::string>& warnings) {
  RigidInertia body;
  if (!link.inertial) return body;
  const urdf::Inertial& in = *link.inertial;
  const std::string who = "link '" + link.name + "'";
  if (!std::isfinite(in.mass) || in.mass < 0.0) {
    throw InvalidInput(who + ": mass " + format_number(in.mass) +
                       " must be non-negative and finite");
  }
  if (in.mass > kMaxMassKg) {
    throw InvalidInput(who + ": mass " + format_number(in.mass) + " kg is more than " +
                       format_number(kMaxMassKg) + " kg");
  }
  Mat3 I;
  I << in.ixx, in.ixy, in.ixz, in.ixy, in.iyy, in.iyz, in.ixz, in.iyz, in.izz;
  if (!I.allFinite()) throw InvalidInput(who + ": inertia has a non-finite entry");
  if (I.cwiseAbs().maxCoeff() > kMaxInertiaKgm2) {
    throw InvalidInput(who + ": inertia has an entry beyond " + format_number(kMaxInertiaKgm2) +
                       " kg m^2");
  }
  const Pose X_link_com = to_pose(in.origin);
  if (!X_link_com.R.allFinite() || !X_link_com.p.allFinite()) {
    throw InvalidInput(who + ": inertial origin has a non-finite value");
  }
  if (X_link_com.p.cwiseAbs().maxCoeff() > kMaxLengthM) {
    throw InvalidInput(who + ": inertial origin " + vec_text(X_link_com.p) + " is more than " +
                       format_number(kMaxLengthM) + " m away");
  }
  const Eigen::SelfAdjointEigenSolver<Mat3> eig(I);
  const Vec3 moments = eig.eigenvalues();
  const double scale = std::max(1.0, I.cwiseAbs().maxCoeff());
  if (moments.minCoeff() < -1e-12 * scale) {
    throw InvalidInput(who + ": inertia is not positive semi-definite (principal moments " +
                       vec_text(moments) + ")");
  }
  const double slack = 1e-9 * scale;
  if (moments[0] + moments[1] < moments[2] - slack) {
    const std::string text = who + ": principal moments " + vec_text(moments) +
                             " violate the triangle inequality (physically impossible; "
                             "typical of lumped models)";
    if (strict) throw InvalidInput(text);
    warnings.push_back(text);
  }
  if (in.mass == 0.0 && I.cwiseAbs().maxCoeff() > 0.0) {
    const std::string text = who +
                             ": mass 0 with a non-zero rotational inertia (principal "
                             "moments " +
                             vec_text(moments) +
                             ") is physically impossible; the inertia is kept as given, "
                             "without mass";
    if (strict) throw InvalidInput(text);
    warnings.push_back(text);
  }
  body.mass_kg = in.mass;
  body.p_BCm = X_link_com.p;
  body.I_Cm_B = X_link_com.R * I * X_link_com.R.transpose();
  return body;
}

bool is_movable(int type) {
  return type == urdf::Joint::REVOLUTE || type == urdf::Joint::CONTINUOUS ||
         type == urdf::Joint::PRISMATIC;
}

const char* type_name(int type) {
  switch (type) {
    case urdf::Joint::REVOLUTE:
      return "revolute";
    case urdf::Joint::CONTINUOUS:
      return "continuous";
    case urdf::Joint::PRISMATIC:
      return "prismatic";
    case urdf::Joint::FLOATING:
      return "floating";
    case urdf::Joint::PLANAR:
      return "planar";
    case urdf::Joint::FIXED:
      return "fixed";
    default:
      return "unknown";
  }
}

void check_joint_origin(const urdf::Joint& joint) {
  const Pose X = to_pose(joint.parent_to_joint_origin_transform);
  if (!X.R.allFinite() || !X.p.allFinite()) {
    throw InvalidInput("joint '" + joint.name + "': origin has a non-finite value");
  }
  if (X.p.cwiseAbs().maxCoeff() > kMaxLengthM) {
    throw InvalidInput("joint '" + joint.name + "': origin " + vec_text(X.p) + " is more than " +
                       format_number(kMaxLengthM) + " m away");
  }
}

class ChainBuilder {
  struct MovingLink {
    const urdf::Link* link;
    int body;
    Pose X_body_link;
  };

 public:
  ChainBuilder(const urdf::ModelInterface& urdf, const UrdfOptions& options)
      : urdf_(urdf), options_(options) {}

  Model build() {
    check_single_parents();
    const urdf::LinkConstSharedPtr base = find_base();
    std::set<std::string> visited;
    check_acyclic(*base, visited);
    const urdf::LinkConstSharedPtr tip = find_tip(base);
    const std::vector<urdf::JointConstSharedPtr> path = path_joints(base, tip);

    // Validate every link and joint below the base (NaN anywhere is an error).
    validate_subtree(*base);

    std::set<std::string>& on_path = on_path_;
    for (const auto& joint : path) on_path.insert(joint->name);

    std::vector<Dof> dofs;
    Pose X_body_next;  // pose of the next joint frame in the current body frame (or the base)
    for (const auto& joint : path) {
      const Pose X_origin = to_pose(joint->parent_to_joint_origin_transform);
      if (joint->type == urdf::Joint::FIXED) {
        X_body_next = X_body_next * X_origin;
        if (!dofs.empty()) {
          // The child link is rigidly part of the current body.
          const urdf::LinkConstSharedPtr child = urdf_.getLink(joint->child_link_name);
          current_body_ = static_cast<int>(dofs.size()) - 1;
          add_rigid_subtree(*child, X_body_next, on_path, dofs.back().body);
        }
        continue;
      }
      if (!is_movable(joint->type)) {
        throw InvalidInput("joint '" + joint->name + "' is " + type_name(joint->type) +
                           "; only revolute, continuous, prismatic and fixed joints are "
                           "supported on the path from base to tip; to use the chain it "
                           "carries, start there with --base " +
                           joint->child_link_name + " (base_link = '" + joint->child_link_name +
                           "' over the API)");
      }
      if (joint->mimic) {
        throw InvalidInput("joint '" + joint->name + "' mimics joint '" + joint->mimic->joint_name +
                           "'; mimic joints on the path from base to tip are not supported");
      }
      dofs.push_back(make_dof(*joint, X_body_next * X_origin));
      X_body_next = Pose{};
      const urdf::LinkConstSharedPtr child = urdf_.getLink(joint->child_link_name);
      current_body_ = static_cast<int>(dofs.size()) - 1;
      add_rigid_subtree(*child, Pose{}, on_path, dofs.back().body);
    }
    if (static_cast<int>(dofs.size()) > options_.limits.max_dof) {
      throw InvalidInput("the chain has " + std::to_string(dofs.size()) +
                         " movable joints, more than the limit max_dof = " +
                         std::to_string(options_.limits.max_dof));
    }
    if (!strict_errors_.empty()) {
      std::string all;
      for (const std::string& e : strict_errors_) all += (all.empty() ? "" : "; ") + e;
      throw InvalidInput(all);
    }
    check_overrides(dofs, on_path);
    LinkGeometry links = link_geometry(*base);
    warn_held_joints();
    warn_implausible_scale(dofs, X_body_next);
    warn_joints_moving_no_inertia(dofs);
    return Model(urdf_.getName(), base->name, tip->name, std::move(dofs), X_body_next,
                 std::move(warnings_), std::move(links));
  }

 private:
  // urdfdom accepts a link that is the child of two joints (keeping the last): reject it.
  void check_single_parents() const {
    std::map<std::string, std::string> parent_joint_of;
    for (const auto& [name, joint] : urdf_.joints_) {
      const auto [it, inserted] = parent_joint_of.emplace(joint->child_link_name, name);
      if (!inserted) {
        throw InvalidInput("link '" + joint->child_link_name + "' is the child of two joints, '" +
                           it->second + "' and '" + name + "' (a kinematic loop)");
      }
    }
  }

  // Depth first, in document order, with an explicit stack (no recursion on deep chains).
  void check_acyclic(const urdf::Link& root, std::set<std::string>& visited) const {
    std::vector<const urdf::Link*> pending{&root};
    while (!pending.empty()) {
      const urdf::Link& link = *pending.back();
      pending.pop_back();
      if (!visited.insert(link.name).second) {
        throw InvalidInput("the URDF has a cycle through link '" + link.name + "'");
      }
      for (auto child = link.child_links.rbegin(); child != link.child_links.rend(); ++child) {
        pending.push_back(child->get());
      }
    }
  }

  urdf::LinkConstSharedPtr find_base() const {
    if (options_.base_link.empty()) return urdf_.getRoot();
    urdf::LinkConstSharedPtr link = urdf_.getLink(options_.base_link);
    if (!link) {
      throw InvalidInput("base link '" + options_.base_link +
                         "' is not in the URDF; links: " + list_names(all_links()));
    }
    return link;
  }

  urdf::LinkConstSharedPtr find_tip(const urdf::LinkConstSharedPtr& base) const {
    std::vector<std::string> leaves;
    collect_leaves(*base, leaves);
    if (!options_.tip_link.empty()) {
      urdf::LinkConstSharedPtr link = urdf_.getLink(options_.tip_link);
      if (!link) {
        throw InvalidInput("tip link '" + options_.tip_link +
                           "' is not in the URDF; leaf links: " + list_names(leaves));
      }
      return link;
    }
    // A leaf attached rigidly before the first movable joint (ROS-Industrial's `base` frame)
    // never moves: it cannot be the tip.
    std::vector<std::string> moved;
    for (const std::string& leaf : leaves) {
      if (moved_by_a_joint(leaf, base->name)) moved.push_back(leaf);
    }
    if (moved.empty()) moved = leaves;
    if (moved.size() != 1) {
      throw InvalidInput(
          "the URDF has " + std::to_string(moved.size()) +
          " leaf links that a joint moves below base '" + base->name +
          "'; choose the tip with --tip LINK (tip_link over the API) among: " + list_names(moved));
    }
    return urdf_.getLink(moved.front());
  }

  // Whether a movable joint lies between the base and the link.
  bool moved_by_a_joint(const std::string& link_name, const std::string& base_name) const {
    urdf::LinkConstSharedPtr link = urdf_.getLink(link_name);
    while (link && link->name != base_name && link->parent_joint) {
      if (is_movable(link->parent_joint->type)) return true;
      link = urdf_.getLink(link->parent_joint->parent_link_name);
    }
    return false;
  }

  void collect_leaves(const urdf::Link& root, std::vector<std::string>& leaves) const {
    std::vector<const urdf::Link*> pending{&root};
    while (!pending.empty()) {
      const urdf::Link& link = *pending.back();
      pending.pop_back();
      if (link.child_links.empty()) leaves.push_back(link.name);
      for (auto child = link.child_links.rbegin(); child != link.child_links.rend(); ++child) {
        pending.push_back(child->get());
      }
    }
  }

  std::vector<std::string> all_links() const {
    std::vector<std::string> names;
    for (const auto& [name, link] : urdf_.links_) names.push_back(name);
    return names;
  }

  std::vector<urdf::JointConstSharedPtr> path_joints(const urdf::LinkConstSharedPtr& base,
                                                     const urdf::LinkConstSharedPtr& tip) const {
    std::vector<urdf::JointConstSharedPtr> reversed;
    urdf::LinkConstSharedPtr link = tip;
    while (link && link->name != base->name) {
      if (!link->parent_joint) break;
      reversed.push_back(link->parent_joint);
      link = urdf_.getLink(link->parent_joint->parent_link_name);
    }
    if (!link || link->name != base->name) {
      throw InvalidInput("tip link '" + tip->name + "' is not below base link '" + base->name +
                         "'");
    }
    return {reversed.rbegin(), reversed.rend()};
  }

  // Iterative (an explicit stack): a 10 000-link chain must not exhaust a worker's stack.
  void validate_subtree(const urdf::Link& root) {
    std::vector<const urdf::Link*> pending{&root};
    std::vector<std::string> ignored;  // warnings are reported for moving links only
    while (!pending.empty()) {
      const urdf::Link& link = *pending.back();
      pending.pop_back();
      link_inertia(link, /*strict=*/false, ignored);
      for (const auto& joint : link.child_joints) {
        check_joint_origin(*joint);
        if (is_movable(joint->type) && joint->type != urdf::Joint::PRISMATIC) {
          const Vec3 axis(joint->axis.x, joint->axis.y, joint->axis.z);
          if (!axis.allFinite())
            throw InvalidInput("joint '" + joint->name + "': axis is not finite");
        }
      }
      for (auto child = link.child_links.rbegin(); child != link.child_links.rend(); ++child) {
        pending.push_back(child->get());
      }
    }
  }

  Dof make_dof(const urdf::Joint& joint, const Pose& X_parent_joint) const {
    const std::string who = "joint '" + joint.name + "'";
    Dof d;
    d.joint_name = joint.name;
    d.child_link = joint.child_link_name;
    d.type = joint.type == urdf::Joint::PRISMATIC ? JointType::kPrismatic : JointType::kRevolute;
    d.continuous = joint.type == urdf::Joint::CONTINUOUS;
    d.X_parent_joint = X_parent_joint;
    const Vec3 axis(joint.axis.x, joint.axis.y, joint.axis.z);
    if (!axis.allFinite() || axis.norm() < 1e-9) {
      throw InvalidInput(who + ": axis " + vec_text(axis) + " must be a finite non-zero vector");
    }
    d.axis = axis.normalized();
    if (d.continuous) {
      d.lower = -M_PI;
      d.upper = M_PI;
    } else {
      if (!joint.limits) throw InvalidInput(who + ": missing <limit> element");
      d.lower = joint.limits->lower;
      d.upper = joint.limits->upper;
      if (!std::isfinite(d.lower) || !std::isfinite(d.upper) || d.lower > d.upper) {
        throw InvalidInput(who + ": limit lower = " + format_number(d.lower) +
                           ", upper = " + format_number(d.upper) + " is not a finite interval");
      }
      if (d.type == JointType::kPrismatic &&
          std::max(std::abs(d.lower), std::abs(d.upper)) > kMaxLengthM) {
        throw InvalidInput(
            who + ": prismatic range [" + format_number(d.lower) + ", " + format_number(d.upper) +
            "] m goes beyond " + std::to_string(static_cast<long>(kMaxLengthM)) +
            " m, which no arm moves (a virtual base joint?); to use the chain "
            "it carries, start there with --base " +
            joint.child_link_name + " (base_link = '" + joint.child_link_name + "' over the API)");
      }
    }
    const auto ov = options_.overrides.find(joint.name);
    const JointOverride* over = ov != options_.overrides.end() ? &ov->second : nullptr;
    if (over && over->velocity_limit) {
      d.velocity_limit = *over->velocity_limit;
      if (!std::isfinite(d.velocity_limit) || d.velocity_limit <= 0.0) {
        throw InvalidInput(who + ": velocity limit override " + format_number(d.velocity_limit) +
                           " must be positive and finite");
      }
    } else if (!joint.limits) {
      d.missing_velocity_limit = MissingVelocityLimit::kNoLimitElement;
    } else if (joint.limits->velocity == 0.0) {
      d.missing_velocity_limit = std::signbit(joint.limits->velocity)
                                     ? MissingVelocityLimit::kNoVelocityAttribute
                                     : MissingVelocityLimit::kZeroInUrdf;
    } else {
      const double v = joint.limits->velocity;
      if (!std::isfinite(v) || v < 0.0) {
        throw InvalidInput(who + ": velocity limit " + format_number(v) +
                           " must be positive and finite; give <limit velocity=...> or "
                           "--velocity-limit " +
                           joint.name + "=V");
      }
      d.velocity_limit = v;
    }
    if (d.velocity_limit > kMaxJointVelocity) {
      throw InvalidInput(who + ": velocity limit " + format_number(d.velocity_limit) +
                         " is more than " + format_number(kMaxJointVelocity));
    }
    if (over && over->acceleration_limit) {
      d.acceleration_limit = *over->acceleration_limit;
      if (!std::isfinite(d.acceleration_limit) || d.acceleration_limit <= 0.0 ||
          d.acceleration_limit > kMaxJointAcceleration) {
        throw InvalidInput(
            who + ": acceleration limit override " + format_number(d.acceleration_limit) +
            " must be positive, finite and at most " + format_number(kMaxJointAcceleration) +
            " (--acceleration-limit " + joint.name +
            "=VALUE, acceleration_limit_radps2 of the API's joint "
            "overrides)");
      }
    }
    if (over && over->armature) {
      d.armature = *over->armature;
      if (!std::isfinite(d.armature) || d.armature < 0.0) {
        throw InvalidInput(who + ": armature override " + format_number(d.armature) +
                           " must be non-negative and finite");
      }
      if (d.armature > kMaxInertiaKgm2) {
        throw InvalidInput(who + ": armature override " + format_number(d.armature) +
                           " is more than " + format_number(kMaxInertiaKgm2));
      }
    }
    return d;
  }

  // Adds `link` (at X_body_link in the body frame) and everything rigidly or off-path attached to
  // it; stops at movable joints of the path. Off-path movable joints are held (see held_value).
  // Pre-order, in document order, with an explicit stack: the same summation order as a
  // recursive walk, without recursion on deep side branches.
  void add_rigid_subtree(const urdf::Link& root, const Pose& X_body_root,
                         const std::set<std::string>& on_path, RigidInertia& body) {
    struct Pending {
      const urdf::Link* link;
      Pose X_body_link;
      const urdf::Joint* held_by;  // the nearest held joint above the link, if any
    };
    std::vector<Pending> pending{{&root, X_body_root, nullptr}};
    while (!pending.empty()) {
      const auto [link, X_body_link, held_by] = pending.back();
      pending.pop_back();
      if (held_by) {
        if (held_by->child_link_name == link->name) held_.push_back(held_by);
        merged_links_.push_back(link->name);
      }
      moving_links_.push_back({link, current_body_, X_body_link});
      std::vector<std::string>& findings = options_.strict ? strict_errors_ : warnings_;
      body = body + link_inertia(*link, /*strict=*/false, findings).transformed(X_body_link);
      for (const auto& joint : link->child_joints) {
        if (!on_path.count(joint->name) &&
            (joint->type == urdf::Joint::FLOATING || joint->type == urdf::Joint::PLANAR)) {
          throw InvalidInput("joint '" + joint->name + "' is " + type_name(joint->type) +
                             "; a body hanging off the chain must be attached by fixed, "
                             "revolute, continuous or prismatic joints");
        }
      }
      for (auto joint = link->child_joints.rbegin(); joint != link->child_joints.rend(); ++joint) {
        if (on_path.count((*joint)->name)) continue;  // handled by the path walk
        const urdf::LinkConstSharedPtr child = urdf_.getLink((*joint)->child_link_name);
        Pose X_body_child = X_body_link * to_pose((*joint)->parent_to_joint_origin_transform);
        const urdf::Joint* held = held_by;
        if (is_movable((*joint)->type)) {
          held = joint->get();
          const double value = held_value(*held);
          if (value != 0.0) X_body_child = X_body_child * joint_motion(*held, value);
        }
        pending.push_back({child.get(), X_body_child, held});
      }
    }
  }

  // The held position of an off-path movable joint: its override, else 0. Throws for an
  // override that is not finite or outside the joint's limits.
  double held_value(const urdf::Joint& joint) const {
    const auto it = options_.overrides.find(joint.name);
    if (it == options_.overrides.end() || !it->second.held) {
      const urdf::Joint* leader = held_leader(joint);
      return leader ? mimic_value(joint, *leader) : 0.0;
    }
    const double value = *it->second.held;
    const std::string who = "held position of joint '" + joint.name + "'";
    if (!std::isfinite(value))
      throw InvalidInput(who + ": " + format_number(value) + " is not finite");
    if (joint.type != urdf::Joint::CONTINUOUS && joint.limits &&
        (value < joint.limits->lower || value > joint.limits->upper)) {
      throw InvalidInput(who + ": " + format_number(value) + " is outside its limits [" +
                         format_number(joint.limits->lower) + ", " +
                         format_number(joint.limits->upper) + "]");
    }
    if (joint.type == urdf::Joint::PRISMATIC && std::abs(value) > kMaxLengthM) {
      throw InvalidInput(who + ": " + format_number(value) + " m is more than " +
                         format_number(kMaxLengthM) + " m");
    }
    return value;
  }

  // The joint off the path that a mimic joint follows (held itself, not a mimic), if any.
  const urdf::Joint* held_leader(const urdf::Joint& joint) const {
    if (!joint.mimic) return nullptr;
    const urdf::JointConstSharedPtr leader = urdf_.getJoint(joint.mimic->joint_name);
    if (!leader || leader->mimic || !is_movable(leader->type)) return nullptr;
    if (on_path_.count(leader->name)) return nullptr;
    return leader.get();
  }

  // multiplier * leader + offset at the leader's held position.
  double mimic_value(const urdf::Joint& joint, const urdf::Joint& leader) const {
    const double value = joint.mimic->multiplier * held_value(leader) + joint.mimic->offset;
    if (!std::isfinite(value) ||
        (joint.type == urdf::Joint::PRISMATIC && std::abs(value) > kMaxLengthM)) {
      throw InvalidInput("joint '" + joint.name + "' mimics joint '" + leader.name +
                         "': multiplier " + format_number(joint.mimic->multiplier) + " * " +
                         format_number(held_value(leader)) + " + offset " +
                         format_number(joint.mimic->offset) + " = " + format_number(value) +
                         " is not a position it can be held at");
    }
    return value;
  }

  // The motion of a joint at position `value` (a rotation or a translation along its axis).
  static Pose joint_motion(const urdf::Joint& joint, double value) {
    const Vec3 axis(joint.axis.x, joint.axis.y, joint.axis.z);
    if (!axis.allFinite() || axis.norm() < 1e-9) {
      throw InvalidInput("joint '" + joint.name + "': axis " + vec_text(axis) +
                         " must be a finite non-zero vector to hold it at " + format_number(value));
    }
    Pose X;
    if (joint.type == urdf::Joint::PRISMATIC) {
      X.p = axis.normalized() * value;
    } else {
      X.R = Eigen::AngleAxisd(value, axis.normalized()).toRotationMatrix();
    }
    return X;
  }

  // One warning for all held joints and the links merged with them, one per mimic joint held.
  void warn_held_joints() {
    if (held_.empty()) return;
    std::string joints;
    for (std::size_t i = 0; i < held_.size() && i < 20; ++i) {
      const urdf::Joint& joint = *held_[i];
      const double value = held_value(joint);
      joints += (i ? ", '" : "'") + joint.name + "' = " + format_number(value);
      if (joint.type != urdf::Joint::CONTINUOUS && joint.limits &&
          (value < joint.limits->lower || value > joint.limits->upper)) {
        joints += " (outside its limits [" + format_number(joint.limits->lower) + ", " +
                  format_number(joint.limits->upper) + "])";
      }
    }
    if (held_.size() > 20) joints += ", ... (" + std::to_string(held_.size()) + " in all)";
    warnings_.push_back(
        "bodies off the base-to-tip path are merged rigidly into the chain with their joints "
        "held: joints " +
        joints + "; links " + list_names(merged_links_) +
        "; --hold JOINT=VALUE sets a held position (rad, m if prismatic)");
    for (const urdf::Joint* joint : held_) {
      if (!joint->mimic) continue;
      const std::string mimics = "joint '" + joint->name + "' mimics joint '" +
                                 joint->mimic->joint_name + "' (multiplier " +
                                 format_number(joint->mimic->multiplier) + ", offset " +
                                 format_number(joint->mimic->offset) + "); it is held at " +
                                 format_number(held_value(*joint));
      const auto it = options_.overrides.find(joint->name);
      const urdf::Joint* leader = held_leader(*joint);
      if (it != options_.overrides.end() && it->second.held) {
        warnings_.push_back(mimics + " as --hold gives, not at multiplier * '" +
                            joint->mimic->joint_name + "' + offset");
      } else if (leader) {
        warnings_.push_back(mimics + " = " + format_number(joint->mimic->multiplier) + " * " +
                            format_number(held_value(*leader)) + " + " +
                            format_number(joint->mimic->offset) + ", following the held '" +
                            leader->name + "' (multiplier * leader + offset)");
      } else {
        warnings_.push_back(mimics +
                            " regardless of that joint: holding a linkage is an approximation");
      }
    }
  }

  // Reach and moving mass beyond any robot arm usually mean millimetres or grams.
  void warn_implausible_scale(const std::vector<Dof>& dofs, const Pose& X_last_tip) {
    Pose X_base_tip;  // at q = 0 every body frame is its joint frame
    double mass = 0.0;
    for (const Dof& d : dofs) {
      X_base_tip = X_base_tip * d.X_parent_joint;
      mass += d.body.mass_kg;
    }
    const double reach = (X_base_tip * X_last_tip).p.norm();
    if (reach > kPlausibleReachM) {
      warnings_.push_back("the tip is " + format_number(reach) +
                          " m from the base at the zero configuration, more than " +
                          std::to_string(static_cast<long>(kPlausibleReachM)) +
                          " m: are the URDF's lengths in millimetres?");
    }
    double travel = 0.0;  // the most the prismatic joints can add to the reach
    std::vector<std::string> prismatic;
    for (const Dof& d : dofs) {
      if (d.type != JointType::kPrismatic) continue;
      travel += std::max(std::abs(d.lower), std::abs(d.upper));
      prismatic.push_back(d.joint_name);
    }
    if (travel > kPlausibleReachM) {
      warnings_.push_back("the prismatic joints " + list_names(prismatic) + " move the tip up to " +
                          format_number(travel) + " m over their ranges, more than " +
                          std::to_string(static_cast<long>(kPlausibleReachM)) +
                          " m, which no arm reaches: are their limits in millimetres, or is one "
                          "a virtual joint (start the chain below it with --base)?");
    }
    if (mass > kPlausibleMassKg) {
      warnings_.push_back("the links the chain moves weigh " + format_number(mass) +
                          " kg in all, more than " +
                          std::to_string(static_cast<long>(kPlausibleMassKg)) +
                          " kg: are the URDF's masses in grams?");
      return;
    }
    // Masses in grams with inertias in kg m^2 shrink the radius of gyration sqrt(I/m) by
    // sqrt(1000): a few centimetres become a millimetre or two.
    double moment = 0.0;
    double weighed = 0.0;
    for (const Dof& d : dofs) {
      const double largest = Eigen::SelfAdjointEigenSolver<Mat3>(d.body.I_Cm_B).eigenvalues()[2];
      if (d.body.mass_kg <= 0.0 || !(largest > 0.0)) continue;
      moment += largest;
      weighed += d.body.mass_kg;
    }
    if (weighed > 0.0 && std::sqrt(moment / weighed) < kPlausibleGyrationRadiusM) {
      warnings_.push_back("the links the chain moves have a radius of gyration sqrt(I/m) of " +
                          format_number(std::round(10000.0 * std::sqrt(moment / weighed)) / 10.0) +
                          " mm (their largest principal moments over their masses), less than " +
                          std::to_string(static_cast<long>(1000.0 * kPlausibleGyrationRadiusM)) +
                          " mm: are the URDF's masses in grams?");
    }
  }

  // A joint whose links (and those beyond) carry no inertia makes the mass matrix singular at
  // every configuration: said at load time, with the flag that fixes it.
  void warn_joints_moving_no_inertia(const std::vector<Dof>& dofs) {
    std::vector<std::string> names;
    bool inertia_beyond = false;
    for (auto d = dofs.rbegin(); d != dofs.rend(); ++d) {
      inertia_beyond =
          inertia_beyond || d->body.mass_kg > 0.0 || d->body.I_Cm_B.cwiseAbs().maxCoeff() > 0.0;
      if (!inertia_beyond && d->armature == 0.0) names.insert(names.begin(), d->joint_name);
    }
    if (names.empty()) return;
    const std::string source = options_.source.empty()
                                   ? "the URDF '" + urdf_.getName() + "'"
                                   : "'" + options_.source + "' (robot '" + urdf_.getName() + "')";
    warnings_.push_back(
        source + ": " + (names.size() == 1 ? "joint " : "joints ") + list_names(names) +
        (names.size() == 1 ? " moves" : " move") + " no inertia (no link " +
        (names.size() == 1 ? "it carries" : "they carry") +
        " has an <inertial>), so the mass matrix is singular "
        "and reflected masses, velocities and maps cannot be computed; give each a rotor "
        "inertia with --armature JOINT=VALUE or --armature-file (armature_kgm2 of the API's "
        "joint overrides), or add the links' <inertial> elements");
  }

  const MovingLink* moving_link(const std::string& name) const {
    for (const MovingLink& m : moving_links_) {
      if (m.link->name == name) return &m;
    }
    return nullptr;
  }

  // The link a --link-capsule or --link-region names, which must move with the chain.
  const MovingLink& named_moving_link(const std::string& name, const std::string& field,
                                      const urdf::Link& base) const {
    if (const MovingLink* m = moving_link(name)) return *m;
    std::vector<std::string> moving;
    for (const MovingLink& m : moving_links_) moving.push_back(m.link->name);
    if (!urdf_.getLink(name)) {
      throw InvalidInput(field + ": link '" + name +
                         "': the URDF has no such link; links that "
                         "move: " +
                         list_names(moving));
    }
    throw InvalidInput(field + ": link '" + name + "' does not move (it is fixed to the base '" +
                       base.name +
                       "' before the first movable joint, or not below it), so it cannot touch "
                       "anyone through the arm's motion; links that move: " +
                       list_names(moving));
  }

  static void check_length(double value, const std::string& who, bool positive = false) {
    if (!std::isfinite(value) || value < 0.0 || (positive && value == 0.0) || value > kMaxLengthM) {
      throw InvalidInput(who + " = " + format_number(value) + " must be finite, " +
                         (positive ? "positive" : "non-negative") + " and at most " +
                         format_number(kMaxLengthM) + " m");
    }
  }

  // A hull shape from the vertices read where the mesh file is: bounded, finite, not flat.
  void hull_shape(const LinkHullSpec& hull, const std::string& who, const std::string& filename,
                  LinkShape& shape, int& vertex_total) {
    const std::string field = "link_hulls: " + who;
    if (hull.path != filename) {
      throw InvalidInput(field + ": path '" + hull.path + "' is not the URDF's mesh '" + filename +
                         "'");
    }
    const int count = static_cast<int>(hull.vertices.size());
    if (count > kMaxHullVertices) {
      throw InvalidInput(field + ": " + std::to_string(count) + " vertices, more than the limit " +
                         std::to_string(kMaxHullVertices) + " (--max-hull-vertices at most)");
    }
    vertex_total += count;
    if (vertex_total > kMaxRobotHullVertices) {
      throw InvalidInput(field + ": the robot's hulls have more than " +
                         std::to_string(kMaxRobotHullVertices) +
                         " vertices in all, the limit kMaxRobotHullVertices");
    }
    for (int v = 0; v < count; ++v) {
      const Vec3& p = hull.vertices[static_cast<std::size_t>(v)];
      if (!p.allFinite() || p.cwiseAbs().maxCoeff() > kMaxLengthM) {
        throw InvalidInput(field + ": vertex " + std::to_string(v) + " " + vec_text(p) +
                           " must be finite and within " + format_number(kMaxLengthM) + " m");
      }
    }
    if (const std::string problem = hull_points_problem(hull.vertices); !problem.empty()) {
      throw InvalidInput(field + ": the hull of mesh '" + filename + "' has " + problem +
                         "; a hull needs 4 points not in one plane");
    }
    if (!std::isfinite(hull.growth_m) || hull.growth_m < 0.0 || !std::isfinite(hull.volume_ratio) ||
        hull.volume_ratio < 1.0 || hull.mesh_hull_vertices < count) {
      throw InvalidInput(field + ": growth_m = " + format_number(hull.growth_m) +
                         ", volume_ratio = " + format_number(hull.volume_ratio) +
                         ", mesh_hull_vertices = " + std::to_string(hull.mesh_hull_vertices) +
                         " must be finite, growth_m >= 0, volume_ratio >= 1 and "
                         "mesh_hull_vertices at least the vertices kept");
    }
    shape.kind = LinkShapeKind::kHull;
    shape.source = LinkShapeSource::kUrdfCollisionMesh;
    shape.hull_vertices = hull.vertices;
    shape.mesh_path = filename;
    shape.mesh_hull_vertices = hull.mesh_hull_vertices;
    shape.growth_m = hull.growth_m;
    shape.volume_ratio = hull.volume_ratio;
    if (hull.mesh_hull_vertices > count) {
      warnings_.push_back(who + ": the convex hull of mesh '" + filename + "' has " +
                          std::to_string(hull.mesh_hull_vertices) + " vertices, " +
                          std::to_string(count) +
                          " kept (--max-hull-vertices): the kept hull contains the mesh and "
                          "reaches at most " +
                          format_number(hull.growth_m) + " m beyond its hull (volume ratio " +
                          format_number(hull.volume_ratio) + ")");
    }
  }

  // Shapes of the moving links (URDF <collision> primitives, then the capsules given), and the
  // links' body regions. Throws InvalidInput naming the link and the field.
  LinkGeometry link_geometry(const urdf::Link& base) {
    LinkGeometry out;
    std::map<std::string, std::map<LinkShapeKind, int>> counts;
    const auto add = [&](LinkShape shape) {
      if (static_cast<int>(out.shapes.size()) >= kMaxLinkShapes) {
        throw InvalidInput("link '" + shape.link + "': more than " +
                           std::to_string(kMaxLinkShapes) +
                           " shapes on the links of the chain (collision primitives and "
                           "capsules), the limit kMaxLinkShapes");
      }
      shape.name =
          std::string(to_string(shape.kind)) + std::to_string(counts[shape.link][shape.kind]++);
      out.shapes.push_back(std::move(shape));
    };
    std::vector<bool> used_hulls(options_.links.hulls.size(), false);
    std::vector<bool> used_unread(options_.links.unread_meshes.size(), false);
    int hull_vertex_total = 0;
    for (const MovingLink& m : moving_links_) {
      out.moving_links.push_back(m.link->name);
      for (std::size_t c = 0; c < m.link->collision_array.size(); ++c) {
        const urdf::Collision& collision = *m.link->collision_array[c];
        if (!collision.geometry) continue;
        const std::string who = "link '" + m.link->name + "': collision " + std::to_string(c);
        LinkShape shape;
        shape.link = m.link->name;
        shape.source = LinkShapeSource::kUrdfCollision;
        shape.body = m.body;
        shape.X_link_shape = to_pose(collision.origin);
        if (!shape.X_link_shape.R.allFinite() || !shape.X_link_shape.p.allFinite() ||
            shape.X_link_shape.p.cwiseAbs().maxCoeff() > kMaxLengthM) {
          throw InvalidInput(who + ": origin " + vec_text(shape.X_link_shape.p) +
                             " must be finite and within " + format_number(kMaxLengthM) + " m");
        }
        shape.X_body_shape = m.X_body_link * shape.X_link_shape;
        switch (collision.geometry->type) {
          case urdf::Geometry::BOX: {
            const auto& box = static_cast<const urdf::Box&>(*collision.geometry);
            shape.kind = LinkShapeKind::kBox;
            shape.box_size = Vec3(box.dim.x, box.dim.y, box.dim.z);
            for (int k = 0; k < 3; ++k) check_length(shape.box_size[k], who + ": box size");
            break;
          }
          case urdf::Geometry::CYLINDER: {
            const auto& cylinder = static_cast<const urdf::Cylinder&>(*collision.geometry);
            shape.kind = LinkShapeKind::kCylinder;
            shape.radius_m = cylinder.radius;
            shape.length_m = cylinder.length;
            check_length(shape.radius_m, who + ": cylinder radius");
            check_length(shape.length_m, who + ": cylinder length");
            break;
          }
          case urdf::Geometry::SPHERE: {
            const auto& sphere = static_cast<const urdf::Sphere&>(*collision.geometry);
            shape.kind = LinkShapeKind::kSphere;
            shape.radius_m = sphere.radius;
            check_length(shape.radius_m, who + ": sphere radius");
            break;
          }
          case urdf::Geometry::MESH: {
            const auto& mesh = static_cast<const urdf::Mesh&>(*collision.geometry);
            const int index = static_cast<int>(c);
            out.meshes.push_back({m.link->name, index, mesh.filename,
                                  Vec3(mesh.scale.x, mesh.scale.y, mesh.scale.z)});
            const LinkHullSpec* hull = nullptr;
            for (std::size_t h = 0; h < options_.links.hulls.size(); ++h) {
              const LinkHullSpec& spec = options_.links.hulls[h];
              if (spec.link == m.link->name && spec.collision == index) {
                hull = &spec;
                used_hulls[h] = true;
              }
            }
            if (!hull) {
              UnreadMesh unread{m.link->name, index, mesh.filename,
                                "no hull of it was sent with the robot (the safetymap CLI reads "
                                "the meshes: register --urdf FILE, with --package-path NAME=DIR "
                                "for package:// paths)"};
              for (std::size_t u = 0; u < options_.links.unread_meshes.size(); ++u) {
                const UnreadMesh& given = options_.links.unread_meshes[u];
                if (given.link == m.link->name && given.collision == index) {
                  unread = given;
                  used_unread[u] = true;
                }
              }
              if (unread.path != mesh.filename) {
                throw InvalidInput("unread_meshes: " + who + ": path '" + unread.path +
                                   "' is not the URDF's mesh '" + mesh.filename + "'");
              }
              warnings_.push_back(unread_mesh_message(unread));
              out.unread_meshes.push_back(std::move(unread));
              continue;
            }
            hull_shape(*hull, who, mesh.filename, shape, hull_vertex_total);
            break;
          }
          default:
            continue;
        }
        add(std::move(shape));
      }
    }
    for (std::size_t h = 0; h < used_hulls.size(); ++h) {
      if (used_hulls[h]) continue;
      const LinkHullSpec& spec = options_.links.hulls[h];
      throw InvalidInput("link_hulls[" + std::to_string(h) + "]: link '" + spec.link +
                         "' collision " + std::to_string(spec.collision) +
                         " is not a <collision> mesh of a link that moves");
    }
    for (std::size_t u = 0; u < used_unread.size(); ++u) {
      if (used_unread[u]) continue;
      const UnreadMesh& given = options_.links.unread_meshes[u];
      throw InvalidInput("unread_meshes[" + std::to_string(u) + "]: link '" + given.link +
                         "' collision " + std::to_string(given.collision) +
                         " is not a <collision> mesh of a link that moves");
    }
    for (std::size_t i = 0; i < options_.links.capsules.size(); ++i) {
      const LinkCapsuleSpec& spec = options_.links.capsules[i];
      const std::string field = "link_capsules[" + std::to_string(i) + "]";
      const MovingLink& m = named_moving_link(spec.link, field, base);
      const std::string who = field + ": link '" + spec.link + "'";
      check_length(spec.radius_m, who + ": radius");
      LinkShape shape;
      shape.link = spec.link;
      shape.kind = LinkShapeKind::kCapsule;
      shape.source = LinkShapeSource::kLinkCapsule;
      shape.body = m.body;
      shape.radius_m = spec.radius_m;
      if (spec.segment) {
        for (int e = 0; e < 2; ++e) {
          const Vec3& end = (*spec.segment)[static_cast<std::size_t>(e)];
          if (!end.allFinite() || end.cwiseAbs().maxCoeff() > kMaxLengthM) {
            throw InvalidInput(who + ": segment end " + std::to_string(e + 1) + " " +
                               vec_text(end) + " must be finite and within " +
                               format_number(kMaxLengthM) + " m");
          }
        }
        shape.segment_link = *spec.segment;
      } else {
        const auto& children = m.link->child_joints;
        if (children.size() != 1) {
          std::vector<std::string> names;
          for (const auto& joint : children) names.push_back(joint->name);
          throw InvalidInput(
              who + ": the segment is required: the link has " +
              (children.empty() ? std::string("no child joint")
                                : std::to_string(children.size()) + " child joints (" +
                                      list_names(names) + ")") +
              ", so its default (link origin to its one child joint's origin) does not exist; "
              "give LINK=RADIUS,x1,y1,z1,x2,y2,z2 in the link's frame");
        }
        shape.segment_link = {Vec3::Zero(),
                              to_pose(children.front()->parent_to_joint_origin_transform).p};
      }
      for (int e = 0; e < 2; ++e) {
        const auto k = static_cast<std::size_t>(e);
        shape.segment_body[k] = m.X_body_link.apply(shape.segment_link[k]);
      }
      add(std::move(shape));
    }
    for (const auto& [link, regions] : options_.links.regions) {
      const std::string field = "link_regions['" + link + "']";
      named_moving_link(link, field, base);
      if (regions.empty()) throw InvalidInput(field + ": no region given");
      if (static_cast<int>(regions.size()) > kMaxLinkRegionsPerLink) {
        throw InvalidInput(field + ": " + std::to_string(regions.size()) +
                           " regions, more than the " + std::to_string(kMaxLinkRegionsPerLink) +
                           " body regions there are");
      }
      out.regions[link] = regions;
    }
    return out;
  }

  void check_overrides(const std::vector<Dof>& dofs, const std::set<std::string>& on_path) const {
    std::vector<std::string> names;
    for (const Dof& d : dofs) names.push_back(d.joint_name);
    for (const auto& [name, value] : options_.overrides) {
      if (value.held) check_held_joint(name, on_path);
      if (value.held && !value.velocity_limit && !value.armature && !value.acceleration_limit)
        continue;
      if (std::find(names.begin(), names.end(), name) == names.end()) {
        const urdf::JointConstSharedPtr joint = urdf_.getJoint(name);
        const std::string what =
            joint && joint->type == urdf::Joint::FIXED ? " (it is a fixed joint)" : "";
        throw InvalidInput("override for joint '" + name + "' names no movable joint of the chain" +
                           what + "; joints: " + list_names(names));
      }
    }
  }

  // A held position must name a movable joint off the path whose links the chain carries.
  void check_held_joint(const std::string& name, const std::set<std::string>& on_path) const {
    for (const urdf::Joint* joint : held_) {
      if (joint->name == name) return;
    }
    std::vector<std::string> held_names;
    for (const urdf::Joint* joint : held_) held_names.push_back(joint->name);
    const std::string holdable =
        held_names.empty() ? "this chain holds no joint" : "held joints: " + list_names(held_names);
    const std::string who = "held position for joint '" + name + "'";
    const urdf::JointConstSharedPtr joint = urdf_.getJoint(name);
    if (!joint) throw InvalidInput(who + ": the URDF has no such joint; " + holdable);
    if (on_path.count(name)) {
      throw InvalidInput(who +
                         ": it is on the chain from base to tip, so its position is part of "
                         "each configuration, not held; " +
                         holdable);
    }
    if (!is_movable(joint->type)) {
      throw InvalidInput(who + ": it is " + std::string(type_name(joint->type)) + "; " + holdable);
    }
    throw InvalidInput(who +
                       ": it moves no link of the chain (it is not below the chain's first "
                       "movable joint); " +
                       holdable);
  }

  const urdf::ModelInterface& urdf_;
  const UrdfOptions& options_;
  std::vector<std::string> warnings_;
  std::set<std::string> on_path_;           // the joints from base to tip
  std::vector<std::string> strict_errors_;  // with options_.strict: every impossible inertia
  std::vector<const urdf::Joint*> held_;    // off-path movable joints merged, in walk order
  std::vector<std::string> merged_links_;   // the links below them
  std::vector<MovingLink> moving_links_;    // every link the chain moves, in walk order
  int current_body_ = 0;                    // the body add_rigid_subtree adds to
};

}  // namespace

void check_urdf_text(const std::string& xml) {
  // TinyXML steps over the end of its text after a cut multi-byte sequence, and stops at a NUL
  // byte as if the document ended there: both are refused before it reads them.
  if (const std::size_t at = xml.find('\0'); at != std::string::npos) {
    throw InvalidInput("the URDF has a NUL byte at byte " + std::to_string(at) +
                       ", which XML text cannot hold: the file is not a text file, or it was "
                       "cut or written in UTF-16");
  }
  if (const std::size_t at = first_invalid_utf8(xml); at != std::string::npos) {
    char byte[8];
    std::snprintf(byte, sizeof(byte), "0x%02X", static_cast<unsigned char>(xml[at]));
    throw InvalidInput("the URDF is not valid UTF-8 at byte " + std::to_string(at) + " (" + byte +
                       "): a URDF is read as UTF-8, so save it in that encoding");
  }
}

Model load_urdf_string(const std::string& urdf_xml, const UrdfOptions& options) {
  check_shape(urdf_xml, options.limits);
  std::string errors;
  const urdf::ModelInterfaceSharedPtr urdf =
      parse_capturing(mark_missing_velocities(urdf_xml), errors);
  if (!urdf) {
    if (const std::size_t at = xacro_mark(urdf_xml); at != std::string::npos) {
      throw InvalidInput("the URDF could not be parsed, and it looks like a xacro file ('" +
                         urdf_xml.substr(at, urdf_xml[at] == '$' ? 2 : 11) + "' at byte " +
                         std::to_string(at) + "): " + kRunXacro + "; the parser said: " + errors);
    }
    throw InvalidInput("URDF could not be parsed: " + errors);
  }
  return ChainBuilder(*urdf, options).build();
}

Model load_urdf_file(const std::string& path, const UrdfOptions& options) {
  std::error_code error;
  if (std::filesystem::is_directory(path, error)) {
    throw InvalidInput("cannot read URDF file '" + path + "': it is a directory");
  }
  std::ifstream file(path, std::ios::binary);
  if (!file) throw InvalidInput("cannot read URDF file '" + path + "'");
  std::ostringstream text;
  text << file.rdbuf();
  return load_urdf_string(text.str(), options);
}

}  // namespace safetymap
