#include "server/reply_size.hpp"

#include <cstdint>
#include <limits>

#include "safetymap/v1/safetymap.pb.h"

namespace safetymap::server {
namespace {

namespace pb = ::safetymap::v1;

// The longest a length or tag prefix of a nested message can be (tag 2 bytes, length 5).
constexpr std::size_t kNestedPrefix = 7;
// Worst-case values: a negative int32 and a huge int64 take ten bytes as varints, a non-zero
// double is always written.
constexpr std::int32_t kLongInt32 = -1;
constexpr std::int64_t kLongInt64 = std::numeric_limits<std::int64_t>::max();
constexpr double kSet = 1.5;

std::size_t varint_bytes(std::size_t v) {
  std::size_t n = 1;
  while (v >= 0x80) {
    v >>= 7;
    ++n;
  }
  return n;
}

// A string or packed field of `bytes` payload bytes, with its tag and length.
std::size_t field_bytes(std::size_t bytes) {
  return bytes == 0 ? 0 : 2 + varint_bytes(bytes) + bytes;
}
// Heap bytes of a std::string beyond its object (short strings live inside it).
std::size_t string_heap(std::size_t bytes) {
  return bytes > 15 ? bytes + 1 : 0;
}

// In memory a repeated field's element also takes its pointer slot, and a repeated field grows
// by doubling: room for twice its elements.
constexpr std::size_t kRepeatedSlot = 2 * sizeof(void*);

// Repeated fields' headers and growth, strings' capacity: a quarter more than the parts.
ReplySize with_memory_slack(ReplySize size) {
  size.memory += size.memory / 4;
  return size;
}

ReplySize measured(const google::protobuf::Message& m) {
  return {m.ByteSizeLong() + kNestedPrefix, m.SpaceUsedLong() + kRepeatedSlot};
}

ReplySize string_part(std::size_t bytes) {
  return {field_bytes(bytes), string_heap(bytes)};
}
ReplySize doubles_part(std::size_t n) {
  return {field_bytes(8 * n), 2 * 8 * n};
}

void fill(pb::Stats* s) {
  s->set_min(kSet);
  s->set_p05(kSet);
  s->set_median(kSet);
  s->set_p95(kSet);
  s->set_max(kSet);
}

void fill(pb::Vec3* v) {
  v->set_x(kSet);
  v->set_y(kSet);
  v->set_z(kSet);
}

// Worst-case parts without their strings and series (added per use).
struct Parts {
  ReplySize region, cell, cuboid, refined_base, refined_per_joint, point_figures, payload_cell;
  ReplySize query_config, point_result_base, safe_velocity, per_joint;
  ReplySize point_speed, trajectory_sample, waypoint, grid_point, timed_sample, stretch;
  ReplySize grid_point_speed;

  Parts() {
    pb::RegionFigures r;
    r.set_permitted(true);
    r.set_fraction_faster(kSet);
    fill(r.mutable_safe_velocity_mps());
    fill(r.mutable_allowed_velocity_mps());
    r.set_refined(true);
    r.set_robot_velocity_max_mps(kSet);
    r.set_robot_may_be_faster(true);
    r.set_binding(pb::BINDING_LIMIT_PRESSURE);
    r.set_limit_force_n(kSet);
    r.set_pressure_force_n(kSet);
    region = measured(r);

    pb::DirectionCell c;
    c.set_direction(kLongInt32);
    c.set_count(kLongInt64);
    fill(c.mutable_reflected_mass_kg());
    fill(c.mutable_omega_zero_mps());
    fill(c.mutable_omega_free_mps());
    cell = measured(c);

    pb::Cuboid q;
    q.set_cuboid_id(kLongInt32);
    q.set_index_x(kLongInt32);
    q.set_index_y(kLongInt32);
    q.set_index_z(kLongInt32);
    fill(q.mutable_min_m());
    fill(q.mutable_max_m());
    q.set_sample_count(kLongInt64);
    cuboid = measured(q);

    pb::RefinedRanges ranges;
    for (pb::RefinedExtreme* e :
         {ranges.mutable_reflected_mass_max_kg(), ranges.mutable_reflected_mass_min_kg(),
          ranges.mutable_omega_zero_max_mps(), ranges.mutable_omega_free_max_mps()}) {
      e->set_sampled(kSet);
      e->set_sampled_sample(kLongInt64);
      e->set_refined(kSet);
      fill(e->mutable_reference_point_m());
      e->set_improved(true);
    }
    refined_base = measured(ranges);
    refined_per_joint = {4 * (8 + 3), 4 * 2 * 8};  // four extremes' joint positions, with prefixes

    pb::PointFigures p;
    fill(p.mutable_reflected_mass_kg());
    p.set_has_velocities(true);
    fill(p.mutable_omega_zero_mps());
    fill(p.mutable_omega_free_mps());
    fill(p.mutable_lever_arm_mps());
    point_figures = measured(p);

    pb::PayloadCell pc;
    pc.set_cuboid_id(kLongInt32);
    pc.set_direction(kLongInt32);
    pc.set_count(kLongInt64);
    payload_cell = measured(pc);

    pb::ConfigurationResult config;
    pb::MethodMass* method = config.mutable_method();
    method->set_method(pb::UPDATE_METHOD_POINT_MASS);
    method->mutable_method_mass()->set_mass_kg(kSet);
    method->mutable_method_mass()->set_reachable(true);
    method->mutable_exact_mass()->set_mass_kg(kSet);
    method->mutable_exact_mass()->set_reachable(true);
    method->set_relative_error(kSet);
    query_config = measured(config);

    pb::PointResult point;
    point.mutable_reflected_mass()->set_mass_kg(kSet);
    point.mutable_reflected_mass()->set_reachable(true);
    pb::Velocities* v = point.mutable_max_velocity();
    for (pb::Velocity* mode :
         {v->mutable_omega_zero(), v->mutable_omega_free(), v->mutable_omega_axis(),
          v->mutable_pseudo_inverse(), v->mutable_worst_case_component(), v->mutable_lever_arm()}) {
      mode->set_status(pb::VELOCITY_STATUS_NUMERICAL_FAILURE);
      mode->set_velocity_mps(kSet);
      mode->set_off_axis_mps(kSet);
      mode->set_iterations(kLongInt32);
    }
    fill(point.mutable_position_m());
    point_result_base = measured(point);

    pb::SafeVelocity s;
    s.set_permitted(true);
    s.set_v_max_mps(kSet);
    s.set_reduced_mass_kg(kSet);
    s.set_force_limit_n(kSet);
    s.set_energy_limit_j(kSet);
    s.set_allowed_velocity_mps(kSet);
    s.set_robot_faster(true);
    s.set_binding(pb::BINDING_LIMIT_PRESSURE);
    s.set_force_form_v_max_mps(kSet);
    s.set_pressure_form_v_max_mps(kSet);
    s.set_pressure_force_n(kSet);
    safe_velocity = measured(s);
    // Per joint and point: a joint velocity and a saturated-joint index in each of six modes.
    per_joint = {6 * (8 + 1 + 2), 6 * 2 * (8 + 4)};

    pb::PointSpeed ps;
    ps.set_speed_mps(kSet);
    fill(ps.mutable_direction());
    ps.mutable_reflected_mass()->set_mass_kg(kSet);
    ps.mutable_reflected_mass()->set_reachable(true);
    ps.set_permitted_mps(kSet);
    ps.set_binding(pb::BINDING_LIMIT_PRESSURE);
    ps.set_ratio(kSet);
    point_speed = measured(ps);  // without its region's name

    pb::TrajectorySample ts;
    ts.set_segment(kLongInt32);
    ts.set_step(kLongInt32);
    ts.set_t_s(kSet);
    ts.set_joint_velocity_ratio(kSet);
    ts.set_joint(kLongInt32);
    trajectory_sample = measured(ts);  // without joints and points

    pb::TrajectoryWaypoint w;
    w.set_t_s(kSet);
    waypoint = measured(w);  // without joints

    pb::TimeOptimalGridPoint g;
    g.set_s(kSet);
    g.set_t_s(kSet);
    g.set_sdot(kSet);
    g.set_sddot(kSet);
    g.set_joint_velocity_sdot_max(kSet);
    grid_point = measured(g);  // without its points

    pb::GridPointSpeed gs;
    gs.set_speed_per_sdot_mps(kSet);
    gs.set_permitted_mps(kSet);
    grid_point_speed = measured(gs);

    pb::TimedSample sample;
    sample.set_t_s(kSet);
    timed_sample = measured(sample);  // without joints

    pb::LimitingStretch l;
    l.set_s_begin(kSet);
    l.set_s_end(kSet);
    l.set_t_begin_s(kSet);
    l.set_t_end_s(kSet);
    l.set_limit(pb::TIME_OPTIMAL_LIMIT_POINT_SPEED);
    stretch = measured(l);  // without names
  }
};

const Parts& parts() {
  static const Parts instance;
  return instance;
}

// A velocity's message, set only for a numerical failure (inputs are checked before): the
// solvers' texts for it are shorter than this.
constexpr std::size_t kMessageBytes = 64;

ReplySize regions_part(const std::vector<std::string>& regions, std::size_t note_bytes = 0) {
  ReplySize out;
  for (const std::string& r : regions) {
    out += parts().region;
    out += string_part(r.size());
    if (note_bytes > 0) out += string_part(note_bytes);
  }
  return out;
}

}  // namespace

ReplySize get_map_reply_size(const std::vector<std::size_t>& samples_per_cuboid,
                             std::size_t directions, const std::vector<std::string>& regions,
                             bool series, int refined_dof) {
  const Parts& p = parts();
  ReplySize per_cell = p.cell;
  per_cell += regions_part(regions);
  if (refined_dof > 0) {
    per_cell += p.refined_base;
    const auto dof = static_cast<std::size_t>(refined_dof);
    per_cell += {p.refined_per_joint.wire * dof, p.refined_per_joint.memory * dof};
  }
  ReplySize out;
  for (std::size_t n : samples_per_cuboid) {
    out += p.cuboid;
    for (std::size_t d = 0; d < directions; ++d) {
      out += per_cell;
      if (series) {
        out += doubles_part(n);
        out += doubles_part(n);
      }
    }
  }
  return with_memory_slack(out);
}

ReplySize map_view_reply_size(std::size_t cells, std::size_t cuboids, std::size_t directions) {
  pb::MapView grid;
  fill(grid.mutable_origin_m());
  grid.set_cuboid_side_m(kSet);
  grid.set_axis(pb::MAP_AXIS_Z);
  grid.set_column_axis(pb::MAP_AXIS_Z);
  grid.set_row_axis(pb::MAP_AXIS_Z);
  for (auto set :
       {&pb::MapView::set_first_column, &pb::MapView::set_first_row, &pb::MapView::set_columns,
        &pb::MapView::set_rows, &pb::MapView::set_first_layer, &pb::MapView::set_layers}) {
    (grid.*set)(kLongInt32);
  }
  ReplySize out = measured(grid);
  out += doubles_part(cells);
  // Packed sint32 (zigzag): an id below n takes the bytes of 2 n.
  out += {field_bytes(varint_bytes(2 * cuboids) * cells), 2 * sizeof(std::int32_t) * cells};
  if (directions > 1)
    out += {field_bytes(varint_bytes(2 * directions) * cells), 2 * sizeof(std::int32_t) * cells};
  return with_memory_slack(out);
}

ReplySize update_payload_reply_size(const std::vector<std::size_t>& samples_per_cuboid,
                                    std::size_t directions, const std::vector<std::string>& names,
                                    const std::vector<std::string>& regions, bool series,
                                    std::size_t region_note_bytes) {
  const Parts& p = parts();
  const ReplySize per_region = regions_part(regions, region_note_bytes);
  ReplySize out;
  for (std::size_t n : samples_per_cuboid) {
    for (std::size_t d = 0; d < directions; ++d) {
      out += p.payload_cell;
      for (const std::string& name : names) {
        out += p.point_figures;
        out += string_part(name.size());
        out += per_region;
        if (series) {
          out += doubles_part(n);
          out += doubles_part(n);
        }
      }
    }
  }
  return with_memory_slack(out);
}

ReplySize query_point_reply_size(std::size_t configurations, std::size_t points,
                                 std::size_t point_name_bytes, std::size_t regions,
                                 std::size_t region_text_bytes, int dof) {
  const Parts& p = parts();
  const auto joints = static_cast<std::size_t>(dof);
  ReplySize per_point = p.point_result_base;
  per_point += {p.per_joint.wire * joints, p.per_joint.memory * joints};
  per_point +=
      {6 * field_bytes(kMessageBytes), 6 * string_heap(kMessageBytes)};  // failures' messages
  per_point += {regions * (p.safe_velocity.wire + 8) + region_text_bytes,
                regions * p.safe_velocity.memory + region_text_bytes};
  ReplySize per_config = p.query_config;
  per_config += doubles_part(joints);
  for (std::size_t k = 0; k < points + 1; ++k) per_config += per_point;
  per_config += string_part(point_name_bytes);  // the points' names, all of them
  return with_memory_slack({per_config.wire * configurations, per_config.memory * configurations});
}

ReplySize link_points_reply_size(std::size_t configurations, std::size_t points,
                                 std::size_t link_name_bytes, std::size_t point_name_bytes,
                                 std::size_t region_name_bytes) {
  // Measured with names of the given lengths (their heap share included).
  pb::LinkPointResult r;
  r.set_link(std::string(link_name_bytes, 'x'));
  r.set_point(std::string(point_name_bytes, 'x'));
  r.set_region(std::string(region_name_bytes, 'x'));
  fill(r.mutable_position_m());
  r.set_speed_mps(kSet);
  fill(r.mutable_direction());
  r.mutable_reflected_mass()->set_mass_kg(kSet);
  r.mutable_reflected_mass()->set_reachable(true);
  r.set_permitted_mps(kSet);
  r.set_binding(pb::BINDING_LIMIT_PRESSURE);
  r.set_ratio(kSet);
  r.set_centre_still(true);
  ReplySize per_point = measured(r);
  per_point.memory += kRepeatedSlot;  // the repeated field's spare capacity, at most as much
  pb::LinkLimiting l;
  l.set_link(r.link());
  l.set_point(r.point());
  l.set_region(r.region());
  l.set_binding(pb::BINDING_LIMIT_PRESSURE);
  l.set_ratio(kSet);
  l.set_speed_mps(kSet);
  l.set_permitted_mps(kSet);
  ReplySize per_config = {per_point.wire * points, per_point.memory * points};
  per_config += measured(l);
  return with_memory_slack({per_config.wire * configurations, per_config.memory * configurations});
}

ReplySize check_trajectory_reply_size(std::size_t listed_samples, std::size_t waypoints,
                                      std::size_t points, std::size_t region_name_bytes,
                                      std::size_t header_bytes, int dof) {
  const Parts& p = parts();
  const auto joints = static_cast<std::size_t>(dof);
  ReplySize per_sample = p.trajectory_sample;
  per_sample += doubles_part(joints);
  per_sample += doubles_part(joints);
  ReplySize per_point = p.point_speed;
  per_point += string_part(region_name_bytes);
  for (std::size_t k = 0; k < points; ++k) per_sample += per_point;
  ReplySize per_waypoint = p.waypoint;  // of the retimed trajectory
  per_waypoint += doubles_part(joints);
  per_waypoint += doubles_part(joints);
  ReplySize out = {per_sample.wire * listed_samples, per_sample.memory * listed_samples};
  out += {per_waypoint.wire * waypoints, per_waypoint.memory * waypoints};
  out += doubles_part(waypoints);  // segment factors
  out += {header_bytes, 2 * header_bytes};
  return with_memory_slack(out);
}

ReplySize time_optimal_reply_size(std::size_t grid_points, std::size_t samples,
                                  std::size_t stretches, std::size_t name_bytes,
                                  std::size_t header_bytes, int dof, std::size_t bounded_points) {
  const Parts& p = parts();
  const auto joints = static_cast<std::size_t>(dof);
  ReplySize per_sample = p.timed_sample;
  for (int k = 0; k < 3; ++k) per_sample += doubles_part(joints);
  ReplySize per_stretch = p.stretch;
  for (int k = 0; k < 3; ++k) per_stretch += string_part(name_bytes);
  ReplySize per_grid_point = p.grid_point;
  for (std::size_t k = 0; k < bounded_points; ++k) per_grid_point += p.grid_point_speed;
  ReplySize out = {per_grid_point.wire * grid_points, per_grid_point.memory * grid_points};
  out += {per_sample.wire * samples, per_sample.memory * samples};
  out += {per_stretch.wire * stretches, per_stretch.memory * stretches};
  out += {header_bytes, 2 * header_bytes};
  return with_memory_slack(out);
}

}  // namespace safetymap::server
