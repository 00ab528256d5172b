#include "rpc/convert.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <stdexcept>

#include "core/common/error.hpp"
#include "engine/map_params_json.hpp"

namespace safetymap::rpc {

Vec3 from_proto(const pb::Vec3& v) {
  return {v.x(), v.y(), v.z()};
}

void to_proto(const Vec3& v, pb::Vec3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

void to_proto(const Stats& s, pb::Stats* out) {
  out->set_min(s.min);
  out->set_p05(s.p05);
  out->set_median(s.median);
  out->set_p95(s.p95);
  out->set_max(s.max);
}

Stats from_proto(const pb::Stats& s) {
  return {s.min(), s.p05(), s.median(), s.p95(), s.max()};
}

ContactType from_proto(pb::ContactType contact) {
  switch (contact) {
    case pb::CONTACT_TYPE_UNSPECIFIED:
    case pb::CONTACT_TYPE_TRANSIENT:
      return ContactType::kTransient;
    case pb::CONTACT_TYPE_QUASI_STATIC:
      return ContactType::kQuasiStatic;
    default:
      throw InvalidInput("contact: unknown value " + std::to_string(contact));
  }
}

UpdateMethod from_proto(pb::UpdateMethod method) {
  switch (method) {
    case pb::UPDATE_METHOD_UNSPECIFIED:
    case pb::UPDATE_METHOD_EXACT:
      return UpdateMethod::kExact;
    case pb::UPDATE_METHOD_SCHUR:
      return UpdateMethod::kSchur;
    case pb::UPDATE_METHOD_ROTATION_LOCKED:
      return UpdateMethod::kRotationLocked;
    case pb::UPDATE_METHOD_POINT_MASS:
      return UpdateMethod::kPointMass;
    default:
      throw InvalidInput("method: unknown value " + std::to_string(method));
  }
}

pb::UpdateMethod to_proto(UpdateMethod method) {
  switch (method) {
    case UpdateMethod::kExact:
      return pb::UPDATE_METHOD_EXACT;
    case UpdateMethod::kSchur:
      return pb::UPDATE_METHOD_SCHUR;
    case UpdateMethod::kRotationLocked:
      return pb::UPDATE_METHOD_ROTATION_LOCKED;
    case UpdateMethod::kPointMass:
      return pb::UPDATE_METHOD_POINT_MASS;
    case UpdateMethod::kFromScratch:
      break;
  }
  return pb::UPDATE_METHOD_UNSPECIFIED;
}

pb::VelocityStatus to_proto(VelocityStatus status) {
  switch (status) {
    case VelocityStatus::kOptimal:
      return pb::VELOCITY_STATUS_OPTIMAL;
    case VelocityStatus::kUnreachable:
      return pb::VELOCITY_STATUS_UNREACHABLE;
    case VelocityStatus::kInvalidInput:
      return pb::VELOCITY_STATUS_INVALID_INPUT;
    case VelocityStatus::kNumericalFailure:
      return pb::VELOCITY_STATUS_NUMERICAL_FAILURE;
  }
  return pb::VELOCITY_STATUS_UNSPECIFIED;
}

VelocityStatus from_proto(pb::VelocityStatus status) {
  switch (status) {
    case pb::VELOCITY_STATUS_OPTIMAL:
      return VelocityStatus::kOptimal;
    case pb::VELOCITY_STATUS_UNREACHABLE:
      return VelocityStatus::kUnreachable;
    case pb::VELOCITY_STATUS_NUMERICAL_FAILURE:
      return VelocityStatus::kNumericalFailure;
    default:
      return VelocityStatus::kInvalidInput;
  }
}

MapParams from_proto(const pb::MapParameters& params) {
  MapParams out;
  if (params.has_cuboid_side_m()) out.cuboid_side_m = params.cuboid_side_m();
  if (params.has_samples()) out.samples = params.samples();
  if (params.has_seed()) out.seed = params.seed();
  if (params.directions_size() > 0) {
    out.directions.clear();
    for (const pb::Vec3& d : params.directions()) out.directions.push_back(from_proto(d));
  }
  if (params.has_reference_point_m()) out.p_ER = from_proto(params.reference_point_m());
  if (params.has_bounds_m()) {
    out.bounds = Eigen::AlignedBox3d(from_proto(params.bounds_m().min_m()),
                                     from_proto(params.bounds_m().max_m()));
  }
  return out;
}

void to_proto(const MapParams& params, pb::MapParameters* out) {
  out->set_cuboid_side_m(params.cuboid_side_m);
  out->set_samples(params.samples);
  out->set_seed(params.seed);
  out->clear_directions();
  for (const Vec3& d : params.directions) to_proto(d, out->add_directions());
  to_proto(params.p_ER, out->mutable_reference_point_m());
  if (params.bounds) {
    to_proto(params.bounds->min(), out->mutable_bounds_m()->mutable_min_m());
    to_proto(params.bounds->max(), out->mutable_bounds_m()->mutable_max_m());
  }
}

BuildRefinement refinement_from_proto(const pb::MapParameters& params) {
  BuildRefinement out;
  if (!params.has_refine()) return out;
  const pb::Refinement& refine = params.refine();
  if (!refine.enabled() && (refine.cuboids_size() > 0 || refine.has_starts())) {
    throw InvalidInput("refine: cuboids or starts given but refine.enabled is false");
  }
  out.enabled = refine.enabled();
  out.cuboids.assign(refine.cuboids().begin(), refine.cuboids().end());
  if (refine.has_starts()) out.starts = refine.starts();
  return out;
}

void to_proto(const BuildRefinement& refine, pb::Refinement* out) {
  out->set_enabled(refine.enabled);
  out->clear_cuboids();
  for (int c : refine.cuboids) out->add_cuboids(c);
  out->set_starts(refine.starts);
}

namespace {

void extreme_to_proto(const RefinedExtreme& e, pb::RefinedExtreme* out) {
  out->set_sampled(e.sampled);
  out->set_sampled_sample(e.sampled_sample);
  out->set_refined(e.refined);
  for (Eigen::Index i = 0; i < e.q.size(); ++i) out->add_joint_positions_rad(e.q[i]);
  to_proto(e.p_WR, out->mutable_reference_point_m());
  out->set_improved(e.improved);
}

}  // namespace

void to_proto(const CuboidRefinement& cell, pb::RefinedRanges* out) {
  extreme_to_proto(cell.mass_max, out->mutable_reflected_mass_max_kg());
  extreme_to_proto(cell.mass_min, out->mutable_reflected_mass_min_kg());
  extreme_to_proto(cell.omega_zero_max, out->mutable_omega_zero_max_mps());
  extreme_to_proto(cell.omega_free_max, out->mutable_omega_free_max_mps());
}

pb::BuildPhase to_proto(BuildPhase phase) {
  switch (phase) {
    case BuildPhase::kSampling:
      return pb::BUILD_PHASE_SAMPLING;
    case BuildPhase::kRefining:
      return pb::BUILD_PHASE_REFINING;
  }
  return pb::BUILD_PHASE_UNSPECIFIED;
}

PressureContact from_proto(const pb::Contact& contact) {
  return {contact.location(), contact.area_cm2()};
}

void to_proto(const PressureContact& contact, pb::Contact* out) {
  out->set_location(contact.location);
  out->set_area_cm2(contact.contact_area_cm2);
}

PayloadShape from_proto(const pb::PayloadShape& shape) {
  switch (shape.geometry_case()) {
    case pb::PayloadShape::kBox: {
      const pb::BoxShape& b = shape.box();
      return {BoxShape{from_proto(b.centre_m()), from_proto(b.half_extents_m()),
                       rotation_from_rpy(from_proto(b.rpy_rad()))}};
    }
    case pb::PayloadShape::kCylinder: {
      const pb::CylinderShape& c = shape.cylinder();
      return {CylinderShape{from_proto(c.centre_m()),
                            c.has_axis() ? from_proto(c.axis()) : Vec3::UnitZ(), c.radius_m(),
                            c.half_length_m()}};
    }
    case pb::PayloadShape::kSphere:
      return {SphereShape{from_proto(shape.sphere().centre_m()), shape.sphere().radius_m()}};
    case pb::PayloadShape::kHull: {
      const auto& points = shape.hull().points_m();
      if (points.size() > static_cast<int>(kMaxHullPoints)) {
        throw InvalidInput("payload.shape.hull.points_m has " + std::to_string(points.size()) +
                           " points; at most " + std::to_string(kMaxHullPoints));
      }
      HullShape hull;
      for (const pb::Vec3& p : points) hull.points_m.push_back(from_proto(p));
      return {std::move(hull)};
    }
    case pb::PayloadShape::GEOMETRY_NOT_SET:
      break;
  }
  throw InvalidInput(
      "payload.shape is set but gives no geometry; set one of box, cylinder, "
      "sphere or hull");
}

void to_proto(const PayloadShape& shape, pb::PayloadShape* out) {
  struct Writer {
    pb::PayloadShape* out;
    void operator()(const BoxShape& b) const {
      pb::BoxShape* box = out->mutable_box();
      to_proto(b.centre_m, box->mutable_centre_m());
      to_proto(b.half_extents_m, box->mutable_half_extents_m());
      to_proto(rpy_from_rotation(b.R_EB), box->mutable_rpy_rad());
    }
    void operator()(const CylinderShape& c) const {
      pb::CylinderShape* cylinder = out->mutable_cylinder();
      to_proto(c.centre_m, cylinder->mutable_centre_m());
      to_proto(c.axis, cylinder->mutable_axis());
      cylinder->set_radius_m(c.radius_m);
      cylinder->set_half_length_m(c.half_length_m);
    }
    void operator()(const SphereShape& s) const {
      to_proto(s.centre_m, out->mutable_sphere()->mutable_centre_m());
      out->mutable_sphere()->set_radius_m(s.radius_m);
    }
    void operator()(const HullShape& h) const {
      pb::HullShape* hull = out->mutable_hull();
      for (const Vec3& p : h.points_m) to_proto(p, hull->add_points_m());
    }
  };
  std::visit(Writer{out}, shape.geometry);
}

Payload from_proto(const pb::Payload& payload) {
  Payload out;
  out.mass_kg = payload.mass_kg();
  out.p_ECm = from_proto(payload.com_m());
  const pb::Inertia& I = payload.inertia_kgm2();
  out.I_Cm_E = inertia_from_components(I.ixx(), I.iyy(), I.izz(), I.ixy(), I.ixz(), I.iyz());
  if (payload.has_shape()) out.shape = from_proto(payload.shape());
  if (payload.has_leading_contact()) out.leading_contact = from_proto(payload.leading_contact());
  return out;
}

void to_proto(const Payload& payload, pb::Payload* out) {
  out->set_mass_kg(payload.mass_kg);
  to_proto(payload.p_ECm, out->mutable_com_m());
  pb::Inertia* I = out->mutable_inertia_kgm2();
  I->set_ixx(payload.I_Cm_E(0, 0));
  I->set_iyy(payload.I_Cm_E(1, 1));
  I->set_izz(payload.I_Cm_E(2, 2));
  I->set_ixy(payload.I_Cm_E(0, 1));
  I->set_ixz(payload.I_Cm_E(0, 2));
  I->set_iyz(payload.I_Cm_E(1, 2));
  if (payload.shape) to_proto(*payload.shape, out->mutable_shape());
  if (payload.leading_contact) to_proto(*payload.leading_contact, out->mutable_leading_contact());
}

void to_proto(const PointOfInterest& point, pb::PointOfInterest* out) {
  out->set_name(point.name);
  to_proto(point.p_EP, out->mutable_position_m());
  if (point.contact) to_proto(*point.contact, out->mutable_contact());
}

void to_proto(const std::vector<PointOfInterest>& points,
              google::protobuf::RepeatedPtrField<pb::PointOfInterest>* out) {
  for (const PointOfInterest& point : points) to_proto(point, out->Add());
}

PointOfInterest from_proto(const pb::PointOfInterest& point, std::size_t index) {
  PointOfInterest out{point.name().empty() ? "poi" + std::to_string(index) : point.name(),
                      from_proto(point.position_m()), std::nullopt};
  if (point.has_contact()) out.contact = from_proto(point.contact());
  return out;
}

std::vector<PointOfInterest> from_proto(
    const google::protobuf::RepeatedPtrField<pb::PointOfInterest>& points) {
  std::vector<PointOfInterest> out;
  for (const pb::PointOfInterest& p : points) out.push_back(from_proto(p, out.size()));
  return out;
}

std::map<std::string, JointOverride> from_proto(
    const google::protobuf::RepeatedPtrField<pb::JointOverride>& overrides) {
  std::map<std::string, JointOverride> out;
  for (const pb::JointOverride& o : overrides) {
    if (o.joint().empty()) throw InvalidInput("overrides: a joint override needs a joint name");
    if (out.count(o.joint()))
      throw InvalidInput("overrides: joint '" + o.joint() + "' given twice");
    JointOverride& slot = out[o.joint()];
    if (o.has_velocity_limit_radps()) slot.velocity_limit = o.velocity_limit_radps();
    if (o.has_acceleration_limit_radps2()) slot.acceleration_limit = o.acceleration_limit_radps2();
    if (o.has_armature_kgm2()) slot.armature = o.armature_kgm2();
    if (o.has_held_position_rad()) slot.held = o.held_position_rad();
  }
  return out;
}

engine::RobotSpec from_proto(const pb::RegisterRobotRequest& request) {
  engine::RobotSpec spec;
  spec.name = request.name();
  spec.urdf = request.urdf();
  spec.base_link = request.base_link();
  spec.tip_link = request.tip_link();
  spec.overrides = from_proto(request.overrides());
  spec.links = from_proto(request.link_capsules(), request.link_regions());
  add_meshes(request.link_hulls(), request.unread_meshes(), spec.links);
  return spec;
}

void add_meshes(const google::protobuf::RepeatedPtrField<pb::LinkHull>& hulls,
                const google::protobuf::RepeatedPtrField<pb::UnreadMesh>& unread,
                LinkOptions& out) {
  if (hulls.size() + unread.size() > kMaxLinkShapes) {
    throw InvalidInput(
        "link_hulls and unread_meshes have " + std::to_string(hulls.size() + unread.size()) +
        " meshes, more than the limit " + std::to_string(kMaxLinkShapes) + " shapes of a robot");
  }
  for (int i = 0; i < hulls.size(); ++i) {
    const pb::LinkHull& h = hulls[i];
    const std::string field =
        "link_hulls[" + std::to_string(i) + "].vertices_m: link '" + h.link() + "'";
    if (h.vertices_m_size() % 3 != 0) {
      throw InvalidInput(field + ": " + std::to_string(h.vertices_m_size()) +
                         " numbers, not x y z triples");
    }
    if (h.vertices_m_size() > 3 * kMaxHullVertices) {
      throw InvalidInput(field + ": " + std::to_string(h.vertices_m_size() / 3) +
                         " vertices, more than the limit " + std::to_string(kMaxHullVertices));
    }
    LinkHullSpec spec{h.link(),     h.collision(),   h.path(), {}, h.mesh_hull_vertices(),
                      h.growth_m(), h.volume_ratio()};
    for (int k = 0; k < h.vertices_m_size(); k += 3) {
      spec.vertices.emplace_back(h.vertices_m(k), h.vertices_m(k + 1), h.vertices_m(k + 2));
    }
    out.hulls.push_back(std::move(spec));
  }
  for (int i = 0; i < unread.size(); ++i) {
    const pb::UnreadMesh& u = unread[i];
    if (u.reason().empty() || u.reason().size() > kMaxUnreadReasonBytes) {
      throw InvalidInput("unread_meshes[" + std::to_string(i) + "].reason: link '" + u.link() +
                         "': " + std::to_string(u.reason().size()) + " bytes; give from 1 to " +
                         std::to_string(kMaxUnreadReasonBytes));
    }
    out.unread_meshes.push_back({u.link(), u.collision(), u.path(), u.reason()});
  }
}

void to_proto(const LinkOptions& links, google::protobuf::RepeatedPtrField<pb::LinkHull>* hulls,
              google::protobuf::RepeatedPtrField<pb::UnreadMesh>* unread) {
  for (const LinkHullSpec& h : links.hulls) {
    pb::LinkHull* p = hulls->Add();
    p->set_link(h.link);
    p->set_collision(h.collision);
    p->set_path(h.path);
    for (const Vec3& v : h.vertices) {
      for (int k = 0; k < 3; ++k) p->add_vertices_m(v[k]);
    }
    p->set_mesh_hull_vertices(h.mesh_hull_vertices);
    p->set_growth_m(h.growth_m);
    p->set_volume_ratio(h.volume_ratio);
  }
  to_proto(links.unread_meshes, unread);
}

void to_proto(const std::vector<UnreadMesh>& meshes,
              google::protobuf::RepeatedPtrField<pb::UnreadMesh>* out) {
  for (const UnreadMesh& u : meshes) {
    pb::UnreadMesh* p = out->Add();
    p->set_link(u.link);
    p->set_collision(u.collision);
    p->set_path(u.path);
    p->set_reason(u.reason);
  }
}

void to_proto(const Dof& d, pb::Joint* out) {
  out->set_name(d.joint_name);
  out->set_prismatic(d.type == JointType::kPrismatic);
  out->set_continuous(d.continuous);
  out->set_lower_limit_rad(d.lower);
  out->set_upper_limit_rad(d.upper);
  out->set_velocity_limit_radps(d.velocity_limit);
  out->set_acceleration_limit_radps2(d.acceleration_limit);
  out->set_armature_kgm2(d.armature);
}

LinkOptions from_proto(const google::protobuf::RepeatedPtrField<pb::LinkCapsule>& capsules,
                       const google::protobuf::RepeatedPtrField<pb::LinkRegions>& regions) {
  LinkOptions out;
  if (capsules.size() > kMaxLinkShapes) {
    throw InvalidInput("link_capsules has " + std::to_string(capsules.size()) +
                       " capsules, more than the limit " + std::to_string(kMaxLinkShapes) +
                       " shapes of a robot");
  }
  for (int i = 0; i < capsules.size(); ++i) {
    const pb::LinkCapsule& c = capsules[i];
    LinkCapsuleSpec spec{c.link(), c.radius_m(), std::nullopt};
    if (c.segment_m_size() == 6) {
      spec.segment = std::array<Vec3, 2>{Vec3(c.segment_m(0), c.segment_m(1), c.segment_m(2)),
                                         Vec3(c.segment_m(3), c.segment_m(4), c.segment_m(5))};
    } else if (c.segment_m_size() != 0) {
      throw InvalidInput("link_capsules[" + std::to_string(i) + "].segment_m: link '" + c.link() +
                         "': " + std::to_string(c.segment_m_size()) +
                         " numbers; give 6 (x1 y1 z1 x2 y2 z2, link frame) or none");
    }
    out.capsules.push_back(std::move(spec));
  }
  for (int i = 0; i < regions.size(); ++i) {
    const pb::LinkRegions& r = regions[i];
    if (out.regions.count(r.link())) {
      throw InvalidInput("link_regions[" + std::to_string(i) + "]: link '" + r.link() +
                         "' is given twice; give each link's regions once");
    }
    out.regions[r.link()].assign(r.regions().begin(), r.regions().end());
  }
  return out;
}

void to_proto(const LinkOptions& links,
              google::protobuf::RepeatedPtrField<pb::LinkCapsule>* capsules,
              google::protobuf::RepeatedPtrField<pb::LinkRegions>* regions) {
  for (const LinkCapsuleSpec& c : links.capsules) {
    pb::LinkCapsule* p = capsules->Add();
    p->set_link(c.link);
    p->set_radius_m(c.radius_m);
    if (c.segment) {
      for (const Vec3& end : *c.segment) {
        for (int k = 0; k < 3; ++k) p->add_segment_m(end[k]);
      }
    }
  }
  to_proto(links.regions, regions);
}

void to_proto(const std::map<std::string, std::vector<std::string>>& link_regions,
              google::protobuf::RepeatedPtrField<pb::LinkRegions>* out) {
  for (const auto& [link, names] : link_regions) {
    pb::LinkRegions* p = out->Add();
    p->set_link(link);
    for (const std::string& name : names) p->add_regions(name);
  }
}

void to_proto(const LinkShape& shape, pb::LinkShape* out) {
  out->set_link(shape.link);
  out->set_name(shape.name);
  out->set_kind(std::string(to_string(shape.kind)));
  out->set_source(std::string(to_string(shape.source)));
  if (shape.kind == LinkShapeKind::kCapsule) {
    for (const Vec3& end : shape.segment_link) {
      for (int k = 0; k < 3; ++k) out->add_segment_m(end[k]);
    }
  } else {
    const Mat3& R = shape.X_link_shape.R;
    to_proto(shape.X_link_shape.p, out->mutable_origin_m());
    // URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll).
    const Vec3 rpy(std::atan2(R(2, 1), R(2, 2)), std::asin(std::clamp(-R(2, 0), -1.0, 1.0)),
                   std::atan2(R(1, 0), R(0, 0)));
    to_proto(rpy, out->mutable_origin_rpy_rad());
  }
  if (shape.kind == LinkShapeKind::kBox) to_proto(shape.box_size, out->mutable_box_size_m());
  if (shape.kind != LinkShapeKind::kBox) out->set_radius_m(shape.radius_m);
  if (shape.kind == LinkShapeKind::kCylinder) out->set_length_m(shape.length_m);
  if (shape.kind == LinkShapeKind::kHull) {
    out->clear_radius_m();
    out->set_path(shape.mesh_path);
    for (const Vec3& v : shape.hull_vertices) {
      for (int k = 0; k < 3; ++k) out->add_vertices_m(v[k]);
    }
    out->set_mesh_hull_vertices(shape.mesh_hull_vertices);
    out->set_growth_m(shape.growth_m);
    out->set_volume_ratio(shape.volume_ratio);
  }
}

void to_proto(const engine::Robot& robot, int map_count, pb::Robot* out) {
  const storage::RobotRecord& r = robot.record;
  out->set_id(r.id);
  out->set_name(r.name);
  for (const std::string& other : r.other_names) out->add_other_names(other);
  out->set_base_link(r.base_link);
  out->set_tip_link(r.tip_link);
  out->set_content_hash(r.content_hash);
  out->set_created_unix_ms(r.created_unix_ms);
  out->set_map_count(map_count);
  const Model& model = *robot.model;
  out->set_dof(model.dof());
  for (const Dof& d : model.dofs()) to_proto(d, out->add_joints());
  for (const auto& [joint, o] : engine::Service::parse_overrides_json(r.overrides_json)) {
    pb::JointOverride* p = out->add_overrides();
    p->set_joint(joint);
    if (o.velocity_limit) p->set_velocity_limit_radps(*o.velocity_limit);
    if (o.acceleration_limit) p->set_acceleration_limit_radps2(*o.acceleration_limit);
    if (o.armature) p->set_armature_kgm2(*o.armature);
    if (o.held) p->set_held_position_rad(*o.held);
  }
  for (const std::string& w : model.warnings()) out->add_warnings(w);
  for (const LinkShape& shape : model.links().shapes) to_proto(shape, out->add_link_shapes());
  to_proto(engine::Service::parse_link_options_json(r.overrides_json), out->mutable_link_capsules(),
           out->mutable_link_regions());
  to_proto(model.links().unread_meshes, out->mutable_unread_meshes());
}

void to_proto(const storage::MapRecord& record, const SafetyMap* map, pb::MapInfo* out) {
  out->set_map_id(record.id);
  out->set_robot_id(record.robot_id);
  out->set_sample_count(record.sample_count);
  out->set_checksum(record.checksum);
  out->set_created_unix_ms(record.created_unix_ms);
  if (map) {
    to_proto(map->params, out->mutable_params());
    out->set_drawn(map->drawn);
    out->set_cuboid_count(static_cast<std::int32_t>(map->cuboids.size()));
  }
  const engine::StoredMapParams stored = engine::map_params_from_json(record.params_json);
  if (!map) {
    to_proto(stored.params, out->mutable_params());
    out->set_drawn(stored.params.samples);
  }
  if (stored.refine.enabled) to_proto(stored.refine, out->mutable_params()->mutable_refine());
}

void to_proto(const BodyRegion& region, pb::BodyRegionInfo* out) {
  const double transient = region.transient_permitted ? kTransientFactor : 0.0;
  out->set_name(std::string(region.name));
  out->set_title(std::string(region.title));
  out->set_quasi_static_max_force_n(region.max_force_n);
  out->set_transient_permitted(region.transient_permitted);
  out->set_transient_max_force_n(transient * region.max_force_n);
  out->set_spring_constant_n_per_mm(region.spring_constant_n_per_mm);
  out->set_effective_mass_kg(region.effective_mass_kg);
  for (const BodyLocation& location : region.locations) {
    pb::BodyLocationInfo* l = out->add_locations();
    l->set_name(std::string(location.name));
    l->set_title(std::string(location.title));
    l->set_quasi_static_max_pressure_n_per_cm2(location.max_pressure_n_per_cm2);
    l->set_transient_max_pressure_n_per_cm2(transient * location.max_pressure_n_per_cm2);
  }
}

void to_proto(std::span<const BodyRegion> regions, pb::ListBodyRegionsResponse* out) {
  for (const BodyRegion& region : regions) to_proto(region, out->add_regions());
}

void to_proto(const RegionSummary& region, pb::RegionFigures* out) {
  out->set_region(region.region);
  out->set_permitted(region.permitted);
  out->set_fraction_faster(region.fraction_faster);
  to_proto(region.safe_velocity_mps, out->mutable_safe_velocity_mps());
  to_proto(region.allowed_velocity_mps, out->mutable_allowed_velocity_mps());
  out->set_refined(region.refined);
  out->set_robot_velocity_max_mps(region.robot_velocity_max_mps);
  out->set_robot_may_be_faster(region.robot_may_be_faster);
  out->set_binding(to_proto(region.binding));
  out->set_limit_force_n(region.limit_force_n);
  if (region.pressure_force_n) out->set_pressure_force_n(*region.pressure_force_n);
  out->set_note(region.note);
}

void to_proto(const Cuboid& cuboid, int cuboid_id, pb::Cuboid* out) {
  out->set_cuboid_id(cuboid_id);
  out->set_index_x(cuboid.index.x());
  out->set_index_y(cuboid.index.y());
  out->set_index_z(cuboid.index.z());
  to_proto(cuboid.bounds.min(), out->mutable_min_m());
  to_proto(cuboid.bounds.max(), out->mutable_max_m());
  out->set_sample_count(static_cast<std::int64_t>(cuboid.samples.size()));
}

void to_proto(const DirectionSummary& summary, int direction, pb::DirectionCell* out) {
  out->set_direction(direction);
  out->set_count(summary.count);
  to_proto(summary.reflected_mass_kg, out->mutable_reflected_mass_kg());
  to_proto(summary.omega_zero_mps, out->mutable_omega_zero_mps());
  to_proto(summary.omega_free_mps, out->mutable_omega_free_mps());
}

void add_sample_series(const SafetyMap& map, const Cuboid& cuboid, int direction,
                       pb::DirectionCell* out) {
  const auto D = static_cast<std::size_t>(map.num_directions());
  for (std::int32_t k : cuboid.samples) {
    const std::size_t at = static_cast<std::size_t>(k) * D + static_cast<std::size_t>(direction);
    out->add_sample_reflected_mass_kg(map.reflected_mass_kg[at]);
    out->add_sample_omega_free_mps(map.omega_free_mps[at]);
  }
}

void to_proto(const PointSummary& point, pb::PointFigures* out) {
  out->set_name(point.name);
  to_proto(point.reflected_mass_kg, out->mutable_reflected_mass_kg());
  out->set_has_velocities(point.has_velocities);
  if (point.has_velocities) {
    to_proto(point.omega_zero_mps, out->mutable_omega_zero_mps());
    to_proto(point.omega_free_mps, out->mutable_omega_free_mps());
    to_proto(point.lever_arm_mps, out->mutable_lever_arm_mps());
  }
  for (const RegionSummary& r : point.regions) to_proto(r, out->add_regions());
  out->mutable_sample_mass_kg()->Add(point.sample_mass_kg.begin(), point.sample_mass_kg.end());
  out->mutable_sample_velocity_mps()->Add(point.sample_velocity_mps.begin(),
                                          point.sample_velocity_mps.end());
}

void to_proto(const PayloadCell& cell, pb::PayloadCell* out) {
  out->set_cuboid_id(cell.cuboid);
  out->set_direction(cell.direction);
  out->set_count(cell.count);
  for (const PointSummary& p : cell.points) to_proto(p, out->add_points());
}

engine::QueryRequest from_proto(const pb::QueryPointRequest& request) {
  engine::QueryRequest out;
  out.u = from_proto(request.direction());
  if (request.has_axis()) out.axis = from_proto(request.axis());
  if (request.has_payload()) out.payload = from_proto(request.payload());
  out.points = from_proto(request.points());
  out.method = from_proto(request.method());
  if (request.joint_velocities_radps_size() > 0) {
    const auto& qd = request.joint_velocities_radps();
    out.qd = Eigen::Map<const VecX>(qd.data(), qd.size());
  }
  out.link_regions = from_proto({}, request.link_regions()).regions;
  return out;
}

void to_proto(const VelocityResult& v, pb::Velocity* out) {
  out->set_status(to_proto(v.status));
  out->set_velocity_mps(v.velocity_mps);
  out->set_off_axis_mps(v.off_axis_mps);
  for (Eigen::Index i = 0; i < v.joint_velocity.size(); ++i)
    out->add_joint_velocity_radps(v.joint_velocity[i]);
  for (int j : v.saturated()) out->add_saturated_joints(j);
  out->set_iterations(v.iterations);
  out->set_message(v.message);
}

VelocityResult from_proto(const pb::Velocity& v) {
  VelocityResult out;
  out.status = from_proto(v.status());
  out.velocity_mps = v.velocity_mps();
  out.off_axis_mps = v.off_axis_mps();
  if (v.joint_velocity_radps_size() > kVelocityMaxDof ||
      v.saturated_joints_size() > kVelocityMaxDof) {
    throw InvalidInput("velocity: more joints than this client supports (" +
                       std::to_string(kVelocityMaxDof) + ")");
  }
  out.joint_velocity.resize(v.joint_velocity_radps_size());
  for (int i = 0; i < v.joint_velocity_radps_size(); ++i)
    out.joint_velocity[i] = v.joint_velocity_radps(i);
  out.num_saturated = v.saturated_joints_size();
  for (int i = 0; i < out.num_saturated; ++i)
    out.saturated_joints[static_cast<std::size_t>(i)] = v.saturated_joints(i);
  out.iterations = v.iterations();
  out.message = v.message();
  return out;
}

void to_proto(const ReflectedMass& m, pb::ReflectedMass* out) {
  out->set_mass_kg(m.mass_kg);
  out->set_reachable(m.reachable);
}

ReflectedMass from_proto(const pb::ReflectedMass& m) {
  return {m.mass_kg(), m.reachable()};
}

namespace {

void regions_to_proto(const engine::PointVelocities& v, pb::PointResult* out) {
  for (const engine::RegionVelocity& r : v.regions) {
    to_proto(r.region, r.limit, v.modes.omega_free.velocity_mps, out->add_safe_velocity());
  }
}

void regions_from_proto(const pb::PointResult& p, engine::PointVelocities& out) {
  for (const pb::SafeVelocity& s : p.safe_velocity()) {
    engine::RegionVelocity r;
    r.region = s.region();
    r.limit.permitted = s.permitted();
    r.limit.v_max_m_per_s = s.v_max_mps();
    r.limit.reduced_mass_kg = s.reduced_mass_kg();
    r.limit.force_limit_n = s.force_limit_n();
    r.limit.energy_limit_j = s.energy_limit_j();
    r.limit.note = s.note();
    r.limit.binding = from_proto(s.binding());
    r.limit.force_form_v_max_m_per_s = s.force_form_v_max_mps();
    if (s.has_pressure_form_v_max_mps())
      r.limit.pressure_form_v_max_m_per_s = s.pressure_form_v_max_mps();
    if (s.has_pressure_force_n()) r.limit.pressure_force_n = s.pressure_force_n();
    r.allowed_velocity_mps = s.allowed_velocity_mps();
    r.robot_faster = s.robot_faster();
    out.regions.push_back(std::move(r));
  }
}

void velocities_to_proto(const engine::PointVelocities& v, pb::Velocities* out) {
  to_proto(v.modes.omega_zero, out->mutable_omega_zero());
  to_proto(v.modes.omega_free, out->mutable_omega_free());
  if (v.modes.omega_axis) to_proto(*v.modes.omega_axis, out->mutable_omega_axis());
  to_proto(v.modes.pseudo_inverse, out->mutable_pseudo_inverse());
  to_proto(v.modes.worst_case_component, out->mutable_worst_case_component());
  to_proto(v.lever_arm, out->mutable_lever_arm());
}

engine::PointVelocities velocities_from_proto(const pb::Velocities& v) {
  engine::PointVelocities out;
  out.modes.omega_zero = from_proto(v.omega_zero());
  out.modes.omega_free = from_proto(v.omega_free());
  if (v.has_omega_axis()) out.modes.omega_axis = from_proto(v.omega_axis());
  out.modes.pseudo_inverse = from_proto(v.pseudo_inverse());
  out.modes.worst_case_component = from_proto(v.worst_case_component());
  out.lever_arm = from_proto(v.lever_arm());
  return out;
}

}  // namespace

pb::BindingLimit to_proto(BindingLimit binding) {
  return binding == BindingLimit::kPressure ? pb::BINDING_LIMIT_PRESSURE : pb::BINDING_LIMIT_FORCE;
}

BindingLimit from_proto(pb::BindingLimit binding) {
  return binding == pb::BINDING_LIMIT_PRESSURE ? BindingLimit::kPressure : BindingLimit::kForce;
}

void to_proto(const engine::QueryResult& result, const engine::QueryRequest& request,
              pb::ConfigurationResult* out) {
  pb::PointResult* tip = out->mutable_tip();
  tip->set_name("tip");
  to_proto(result.tip_mass, tip->mutable_reflected_mass());
  velocities_to_proto(result.tip, tip->mutable_max_velocity());
  regions_to_proto(result.tip, tip);
  to_proto(Vec3::Zero().eval(), tip->mutable_position_m());
  for (std::size_t i = 0; i < result.points.size(); ++i) {
    pb::PointResult* p = out->add_points();
    p->set_name(request.points[i].name);
    to_proto(result.point_mass[i], p->mutable_reflected_mass());
    velocities_to_proto(result.points[i], p->mutable_max_velocity());
    regions_to_proto(result.points[i], p);
    to_proto(request.points[i].p_EP, p->mutable_position_m());
  }
  if (result.leading) {
    pb::PointResult* p = out->mutable_leading();
    p->set_name(std::string(kLeadingPointName));
    to_proto(result.leading->mass, p->mutable_reflected_mass());
    velocities_to_proto(result.leading->velocities, p->mutable_max_velocity());
    regions_to_proto(result.leading->velocities, p);
    to_proto(result.leading->p_EP, p->mutable_position_m());
  }
  pb::MethodMass* m = out->mutable_method();
  m->set_method(to_proto(result.method.method));
  to_proto(result.method.method_mass, m->mutable_method_mass());
  to_proto(result.method.exact_mass, m->mutable_exact_mass());
  m->set_relative_error(result.method.relative_error);
  for (const engine::LinkPointFigures& point : result.links) {
    pb::LinkPointResult* p = out->add_links();
    const engine::LinkPointSpeed& f = point.figures;
    p->set_link(point.link);
    p->set_point(point.point);
    to_proto(f.position_m, p->mutable_position_m());
    p->set_speed_mps(f.speed_mps);
    if (f.u) to_proto(*f.u, p->mutable_direction());
    if (f.mass) to_proto(*f.mass, p->mutable_reflected_mass());
    if (f.permitted_mps) p->set_permitted_mps(*f.permitted_mps);
    p->set_region(point.region);
    p->set_binding(to_proto(f.binding));
    p->set_ratio(f.ratio);
    p->set_centre_still(f.centre_still);
  }
  if (result.limiting) {
    const engine::LinkPointFigures& point = result.links[*result.limiting];
    pb::LinkLimiting* l = out->mutable_limiting();
    l->set_link(point.link);
    l->set_point(point.point);
    l->set_region(point.region);
    l->set_binding(to_proto(point.figures.binding));
    l->set_ratio(point.figures.ratio);
    l->set_speed_mps(point.figures.speed_mps);
    l->set_permitted_mps(point.figures.permitted_mps.value_or(0.0));
  }
}

engine::QueryResult from_proto(const pb::ConfigurationResult& result) {
  engine::QueryResult out;
  out.tip_mass = from_proto(result.tip().reflected_mass());
  out.tip = velocities_from_proto(result.tip().max_velocity());
  regions_from_proto(result.tip(), out.tip);
  for (const pb::PointResult& p : result.points()) {
    out.point_mass.push_back(from_proto(p.reflected_mass()));
    out.points.push_back(velocities_from_proto(p.max_velocity()));
    regions_from_proto(p, out.points.back());
  }
  if (result.has_leading()) {
    engine::LeadingPointResult& leading = out.leading.emplace();
    leading.p_EP = from_proto(result.leading().position_m());
    leading.mass = from_proto(result.leading().reflected_mass());
    leading.velocities = velocities_from_proto(result.leading().max_velocity());
    regions_from_proto(result.leading(), leading.velocities);
  }
  out.method.method = from_proto(result.method().method());
  out.method.method_mass = from_proto(result.method().method_mass());
  out.method.exact_mass = from_proto(result.method().exact_mass());
  out.method.relative_error = result.method().relative_error();
  for (const pb::LinkPointResult& p : result.links()) {
    engine::LinkPointFigures& point = out.links.emplace_back();
    point.link = p.link();
    point.point = p.point();
    point.region = p.region();
    engine::LinkPointSpeed& f = point.figures;
    f.position_m = from_proto(p.position_m());
    f.speed_mps = p.speed_mps();
    if (p.has_direction()) f.u = from_proto(p.direction());
    if (p.has_reflected_mass()) f.mass = from_proto(p.reflected_mass());
    if (p.has_permitted_mps()) f.permitted_mps = p.permitted_mps();
    f.region = p.region().empty() ? -1 : 0;
    f.binding = from_proto(p.binding());
    f.ratio = p.ratio();
    f.centre_still = p.centre_still();
  }
  if (result.has_limiting()) {
    for (std::size_t k = 0; k < out.links.size(); ++k) {
      if (out.links[k].link == result.limiting().link() &&
          out.links[k].point == result.limiting().point()) {
        out.limiting = k;
        break;
      }
    }
  }
  return out;
}

void to_proto(const SafetyMap& map, std::int64_t first, int count, pb::SampleBlock* out) {
  if (first < 0 || count < 1 || first + count > map.size()) {
    throw std::logic_error("sample block [" + std::to_string(first) + ", +" +
                           std::to_string(count) + ") outside the map's " +
                           std::to_string(map.size()) + " samples");
  }
  out->Clear();
  out->set_first_sample(first);
  out->set_count(count);
  const auto k0 = static_cast<std::size_t>(first), n = static_cast<std::size_t>(count);
  const auto dof = static_cast<std::size_t>(map.dof);
  const auto D = static_cast<std::size_t>(map.num_directions());
  out->mutable_cuboid_id()->Add(map.cuboid.begin() + static_cast<std::ptrdiff_t>(k0),
                                map.cuboid.begin() + static_cast<std::ptrdiff_t>(k0 + n));
  out->mutable_joint_positions_rad()->Add(
      map.q.begin() + static_cast<std::ptrdiff_t>(k0 * dof),
      map.q.begin() + static_cast<std::ptrdiff_t>((k0 + n) * dof));
  auto* tip = out->mutable_tip_position_m();
  tip->Reserve(static_cast<int>(3 * n));
  for (std::size_t k = k0; k < k0 + n; ++k) {
    for (int j = 0; j < 3; ++j) tip->AddAlreadyReserved(map.X_WE[k].p[j]);
  }
  const auto range = [&](const std::vector<double>& v,
                         google::protobuf::RepeatedField<double>* to) {
    to->Add(v.begin() + static_cast<std::ptrdiff_t>(k0 * D),
            v.begin() + static_cast<std::ptrdiff_t>((k0 + n) * D));
  };
  range(map.reflected_mass_kg, out->mutable_reflected_mass_kg());
  range(map.omega_zero_mps, out->mutable_omega_zero_mps());
  range(map.omega_free_mps, out->mutable_omega_free_mps());
}

void to_proto(const std::string& region, const SafeVelocity& safe, double robot_velocity_mps,
              pb::SafeVelocity* out) {
  out->set_region(region);
  out->set_permitted(safe.permitted);
  out->set_v_max_mps(safe.v_max_m_per_s);
  out->set_reduced_mass_kg(safe.reduced_mass_kg);
  out->set_force_limit_n(safe.force_limit_n);
  out->set_energy_limit_j(safe.energy_limit_j);
  out->set_allowed_velocity_mps(std::min(robot_velocity_mps, safe.v_max_m_per_s));
  out->set_robot_faster(robot_velocity_mps > safe.v_max_m_per_s);
  out->set_note(safe.note);
  out->set_binding(to_proto(safe.binding));
  out->set_force_form_v_max_mps(safe.force_form_v_max_m_per_s);
  if (safe.pressure_form_v_max_m_per_s)
    out->set_pressure_form_v_max_mps(*safe.pressure_form_v_max_m_per_s);
  if (safe.pressure_force_n) out->set_pressure_force_n(*safe.pressure_force_n);
}

}  // namespace safetymap::rpc
