#pragma once
// The whole arm against ISO/TS 15066 (issue #26): every checked point of the shapes on the
// links (core/model/link_shapes.hpp), each along its own direction of motion, with the exact
// reflected mass of the whole arm and the payload (docs/physics.md, section 11).
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/biomech/iso_ts_15066.hpp"
#include "core/kinematics/kinematics.hpp"
#include "core/payload/payload.hpp"

namespace safetymap::engine {

/// The most checked points one request compares (a cylinder has 32, a box 8).
inline constexpr std::size_t kMaxLinkCheckedPoints = 4096;

/// The checked points of a model's shapes and the regions each is compared with.
struct LinkPointPlan {
  std::vector<LinkCheckedPoint> points;
  std::vector<std::string> point_links;               // each point's link
  std::vector<int> region_set;                        // each point's index into region_sets
  std::vector<std::vector<std::string>> region_sets;  // the defaults, then per-link sets
  std::vector<bool> region_set_from_link;             // a link's regions (not the defaults)
};

/// Throws InvalidInput naming the link for a robot's link region (--link-region) that is not an
/// ISO/TS 15066 body region or is repeated.
void check_link_regions(const Model& model);

/// Plans the points of the model's shapes. A link's regions are the request's `link_regions`
/// for it, else the robot's (--link-region), else `default_regions`. Throws InvalidInput naming
/// the link and the field: a region that is not a body region or repeated, a link of
/// `link_regions` that has no shape or does not move, a point left without any region, more
/// than kMaxLinkCheckedPoints points. Throws NotApplicable with unread_mesh_message for a
/// link whose collision mesh was not read and that has no capsule in its place.
LinkPointPlan plan_link_points(
    const Model& model, const std::vector<std::string>& default_regions,
    const std::map<std::string, std::vector<std::string>>& link_regions = {});

/// One checked point at one state. Below kNoMotionSpeedMps it is not compared (no direction,
/// mass or permitted speed; ratio 0).
struct LinkPointSpeed {
  Vec3 position_m = Vec3::Zero();  // base axes: the point compared (offset along its motion)
  double speed_mps = 0.0;
  std::optional<Vec3> u;
  std::optional<ReflectedMass> mass;  // exact along u: the whole arm with the payload
  std::optional<double> permitted_mps;
  int region = -1;  // index into the point's region set
  BindingLimit binding = BindingLimit::kForce;
  double ratio = 0.0;
  bool centre_still = false;  // a sphere's centre or capsule's end that does not move
};

/// Scratch of one thread for one model: sized once, reused for every state.
struct LinkScratch {
  MatX M_star;  // M + J^T C J (the payload), then its Cholesky factor
  Mat6X CJ;
  Mat3X J_v;
  VecX w;
  explicit LinkScratch(int dof = 0);
};

struct LinkPointsAtState {
  std::vector<LinkPointSpeed> points;  // in plan order
  double max_ratio = 0.0;
  std::optional<int> limiting;  // the compared point with the largest ratio
  int centres_still = 0;        // points not compared because their centre does not move
  LinkScratch scratch;
};

/// Every planned point at (q, qd), after forward_kinematics, tip_jacobian and mass_matrix on
/// `ws` at q. Allocates nothing once `out` has been used with this plan and model. Throws
/// NotApplicable when M (with the payload) is not positive definite.
void link_points_after_dynamics(const Model& model, const Workspace& ws, const LinkPointPlan& plan,
                                const std::optional<Payload>& payload, ContactType contact,
                                const Eigen::Ref<const VecX>& qd, LinkPointsAtState& out);

/// The same from (q, qd): checks q (size, finite, within limits) and qd (size, finite), naming
/// `q_field` and `qd_field`, then computes the kinematics and M.
void link_points_at(const Model& model, Workspace& ws, const LinkPointPlan& plan,
                    const std::optional<Payload>& payload, ContactType contact,
                    const Eigen::Ref<const VecX>& q, const Eigen::Ref<const VecX>& qd,
                    LinkPointsAtState& out, const char* q_field = "q", const char* qd_field = "qd");

/// The warning for points whose centre does not move (their surface may still turn about it).
std::string centre_still_warning(int count);

}  // namespace safetymap::engine
