#pragma once
// Immutable kinematic-dynamic model of a serial chain, shared read-only between threads.
// Per-thread scratch memory lives in Workspace (core/model/workspace.hpp).
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "core/common/types.hpp"
#include "core/model/link_shapes.hpp"
#include "core/model/rigid_inertia.hpp"

namespace safetymap {

enum class JointType { kRevolute, kPrismatic };

/// Why a joint has no velocity limit (velocity_limit is then 0). Only what uses the limits
/// (velocities, maps) needs them; kinematics and dynamics do not.
enum class MissingVelocityLimit { kNone, kNoLimitElement, kZeroInUrdf, kNoVelocityAttribute };

/// One degree of freedom of the chain and the rigid body it moves.
///
/// The body frame of dof i coincides with the URDF child-link frame of its joint. It is placed
/// at X_parent_joint in the body frame of dof i-1 (or of the base for i = 0) and then moves by
/// q_i about/along `axis`. `body` collects every link rigidly attached to it: its child link,
/// links behind fixed joints, and whole subtrees hanging off the base->tip path, whose own
/// movable joints are held at position 0.
struct Dof {
  std::string joint_name;
  std::string child_link;
  JointType type = JointType::kRevolute;
  bool continuous = false;
  Pose X_parent_joint;        // joint frame in the previous body frame, at q = 0
  Vec3 axis = Vec3::UnitZ();  // unit vector, joint frame
  double lower = -std::numeric_limits<double>::infinity();  // rad or m
  double upper = std::numeric_limits<double>::infinity();   // rad or m
  double velocity_limit = 0.0;  // rad/s or m/s, > 0 (0 when missing_velocity_limit says why)
  MissingVelocityLimit missing_velocity_limit = MissingVelocityLimit::kNone;
  double armature = 0.0;  // rotor inertia reflected to the joint, kg m^2 (or kg)
  RigidInertia body;      // in the body frame
  /// rad/s^2 or m/s^2, from an override (URDF has none); 0: none given.
  double acceleration_limit = 0.0;
};

/// Magnitudes beyond any robot or payload, refused as input so that no product of them can
/// overflow (a 1e300 kg link would otherwise yield infinite masses that look like results).
inline constexpr double kMaxMassKg = 1e6;
inline constexpr double kMaxLengthM = 1e3;        // positions, offsets, points
inline constexpr double kMaxInertiaKgm2 = 1e9;    // each rotational inertia entry
inline constexpr double kMaxJointVelocity = 1e6;  // rad/s or m/s
/// rad/s^2 or m/s^2.
inline constexpr double kMaxJointAcceleration = 1e9;

/// Beyond these a model is most likely in the wrong units (millimetres, grams): the loader warns.
inline constexpr double kPlausibleReachM = 20.0;            // base to tip at the zero configuration
inline constexpr double kPlausibleMassKg = 10000.0;         // every link the chain moves
inline constexpr double kPlausibleGyrationRadiusM = 0.005;  // sqrt(sum I_max / sum m), moving links

/// Limits on model construction. Links, joints and XML depth are checked on the text before
/// it is parsed (the XML parser recurses once per nesting level).
/// A URDF <collision><geometry><mesh> of a moving link, as written.
struct MeshCollision {
  std::string link;
  int collision = 0;  // index among the link's <collision> elements
  std::string filename;
  Vec3 scale = Vec3::Ones();
};

/// The links' shapes and body regions (issue #26), resolved by the URDF loader.
struct LinkGeometry {
  std::vector<LinkShape> shapes;
  std::map<std::string, std::vector<std::string>> regions;  // link -> body regions
  std::vector<std::string> moving_links;  // links the chain moves, base to tip (for messages)
  std::vector<MeshCollision> meshes;      // the <collision> meshes of the moving links
  std::vector<UnreadMesh> unread_meshes;  // those without a hull, with the reason
};

struct ModelLimits {
  int max_links = 1000;    // <link> elements
  int max_joints = 1000;   // <joint> elements (fixed ones included)
  int max_xml_depth = 64;  // element nesting; <robot> is depth 1
  int max_dof = 32;
};

class Model {
 public:
  /// Validates and freezes a chain. Throws InvalidInput naming the joint and value at fault.
  Model(std::string name, std::string base_link, std::string tip_link, std::vector<Dof> dofs,
        Pose X_last_tip, std::vector<std::string> warnings = {}, LinkGeometry links = {});

  const std::string& name() const { return name_; }
  const std::string& base_link() const { return base_link_; }
  const std::string& tip_link() const { return tip_link_; }
  int dof() const { return static_cast<int>(dofs_.size()); }
  const std::vector<Dof>& dofs() const { return dofs_; }
  const Dof& dof_at(int i) const { return dofs_[static_cast<std::size_t>(i)]; }
  /// Tip frame in the body frame of the last dof.
  const Pose& X_last_tip() const { return X_last_tip_; }
  /// Non-fatal findings of the loader (e.g. inertias violating the triangle inequality).
  const std::vector<std::string>& warnings() const { return warnings_; }
  /// Shapes on the moving links and each link's body regions (empty when none are given).
  const LinkGeometry& links() const { return links_; }
  /// k + 1 for dof i's axis along +e_k of its joint frame, -(k + 1) along -e_k, 0 for any other
  /// axis: forward kinematics turns two columns for a coordinate axis.
  int coordinate_axis(int i) const { return coordinate_axes_[static_cast<std::size_t>(i)]; }

  std::vector<std::string> joint_names() const;
  VecX lower_limits() const;
  VecX upper_limits() const;
  /// Throws InvalidInput (see check_velocity_limits) when a joint has none.
  VecX velocity_limits() const;
  /// Throws InvalidInput listing every joint without a velocity limit, each with its reason (no
  /// <limit> element, or velocity="0"), and naming the override that supplies one.
  void check_velocity_limits() const;
  /// Each joint's acceleration limit from the overrides; NaN where none is given.
  VecX acceleration_limits() const;

  /// Throws InvalidInput unless q has dof() finite entries (named `field` in the message).
  void check_configuration(const Eigen::Ref<const VecX>& q, const char* field = "q") const;
  /// check_configuration, and every entry within its joint's limits (continuous joints have
  /// none; no tolerance). For configurations a user gives, checked once where a request enters.
  void check_configuration_in_limits(const Eigen::Ref<const VecX>& q,
                                     const char* field = "q") const;

 private:
  std::string name_;
  std::string base_link_;
  std::string tip_link_;
  std::vector<Dof> dofs_;
  Pose X_last_tip_;
  std::vector<std::string> warnings_;
  LinkGeometry links_;
  std::vector<int> coordinate_axes_;
};

}  // namespace safetymap
