// The reply-size bounds (server/reply_size.hpp) against real replies built by the handlers in
// process: every bound is at least the reply's serialized size and its in-memory size
// (SpaceUsedLong), and not so loose that it would refuse replies far below the limit (at most
// twice the serialized size, plus 4 KiB).
#include "server/reply_size.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "engine/service.hpp"
#include "server/admission.hpp"
#include "server/handlers.hpp"
#include "server/status.hpp"
#include "storage/sqlite/sqlite_store.hpp"

namespace safetymap::testing {
namespace {

namespace pb = ::safetymap::v1;
using server::Admission;
using server::ReplySize;

struct Fixture {
  Fixture() : store(":memory:"), service(store), handlers(service, server::RequestLimits{}) {
    service.register_shipped_robots();
    pb::BuildMapRequest request;
    request.set_robot("puma560");
    request.mutable_params()->set_samples(3000);
    pb::BuildResult result;
    const std::atomic<bool> cancel{false};
    handlers.build_map(
        request, [](BuildPhase, double) {}, cancel, result, ticket());
    map_id = result.map().map_id();
  }

  Admission::Ticket& ticket() {
    tickets.emplace_back(std::make_unique<Admission::Ticket>());
    admission.open(*tickets.back(), "test");
    return *tickets.back();
  }

  storage::SqliteStore store;
  engine::Service service;
  server::Handlers handlers;
  Admission admission{server::AdmissionLimits{}};
  std::vector<std::unique_ptr<Admission::Ticket>> tickets;
  std::int64_t map_id = 0;
  const std::atomic<bool> cancel{false};
};

void expect_bounds(const ReplySize& bound, const google::protobuf::Message& reply,
                   const std::string& what) {
  const std::size_t wire = reply.ByteSizeLong();
  EXPECT_GE(bound.wire, wire) << what;
  EXPECT_GE(bound.memory, reply.SpaceUsedLong()) << what;
  EXPECT_LE(bound.wire, 2 * wire + 4096) << what;
}

std::vector<std::size_t> sample_counts(const pb::GetMapResponse& reply) {
  std::vector<std::size_t> out;
  for (const pb::Cuboid& c : reply.cuboids())
    out.push_back(static_cast<std::size_t>(c.sample_count()));
  return out;
}

TEST(ReplySize, GetMapBoundsTheRealReply) {
  Fixture f;
  for (const bool series : {false, true}) {
    for (const std::vector<std::string>& regions :
         {std::vector<std::string>{},
          std::vector<std::string>{"chest", "hand_fingers", "skull_forehead"}}) {
      pb::GetMapRequest request;
      request.mutable_map()->set_map_id(f.map_id);
      for (const std::string& r : regions) request.add_regions(r);
      if (series) request.set_series_limit(1'000'000);
      pb::GetMapResponse reply;
      f.handlers.get_map(request, reply, f.cancel, f.ticket());
      ReplySize bound = server::get_map_reply_size(sample_counts(reply), 6, regions, series, 0);
      pb::GetMapResponse header;
      *header.mutable_map() = reply.map();
      bound.wire += header.ByteSizeLong();
      bound.memory += header.SpaceUsedLong();
      expect_bounds(
          bound, reply,
          "series " + std::to_string(series) + ", regions " + std::to_string(regions.size()));
    }
  }
}

TEST(ReplySize, MapViewBoundsTheRealReply) {
  Fixture f;
  for (const pb::MapAxis axis : {pb::MAP_AXIS_X, pb::MAP_AXIS_Z}) {
    for (const int directions : {1, 6}) {
      pb::GetMapRequest request;
      request.mutable_map()->set_map_id(f.map_id);
      request.mutable_view()->set_figure(pb::VIEW_FIGURE_SAFE_VELOCITY);
      request.mutable_view()->set_axis(axis);
      request.add_regions("hand_fingers");
      if (directions == 1) request.add_directions(2);
      pb::GetMapResponse reply;
      f.handlers.get_map(request, reply, f.cancel, f.ticket());
      ASSERT_GT(reply.view().values_size(), 0);
      ReplySize bound =
          server::map_view_reply_size(static_cast<std::size_t>(reply.view().values_size()),
                                      static_cast<std::size_t>(reply.map().cuboid_count()),
                                      static_cast<std::size_t>(directions));
      pb::GetMapResponse header;
      *header.mutable_map() = reply.map();
      bound.wire += header.ByteSizeLong();
      bound.memory += header.SpaceUsedLong();
      expect_bounds(bound, reply,
                    "axis " + std::to_string(axis) + ", directions " + std::to_string(directions));
    }
  }
}

TEST(ReplySize, UpdatePayloadBoundsTheRealReply) {
  Fixture f;
  pb::GetMapRequest all;
  all.mutable_map()->set_map_id(f.map_id);
  pb::GetMapResponse map;
  f.handlers.get_map(all, map, f.cancel, f.ticket());
  for (const bool series : {false, true}) {
    pb::UpdatePayloadRequest request;
    request.mutable_map()->set_map_id(f.map_id);
    request.mutable_payload()->set_mass_kg(2);
    request.set_velocities(true);
    std::vector<std::string> names = {"tip"};
    for (int p = 0; p < 3; ++p) {
      pb::PointOfInterest* point = request.add_points();
      point->set_name("corner_" + std::to_string(p));
      point->mutable_position_m()->set_z(0.05 * (p + 1));
      names.push_back(point->name());
    }
    const std::vector<std::string> regions = {"chest", "face"};
    for (const std::string& r : regions) request.add_regions(r);
    if (series) request.set_series_limit(1'000'000);
    pb::UpdatePayloadResponse reply;
    f.handlers.update_payload(request, reply, f.cancel, f.ticket());
    ReplySize bound =
        server::update_payload_reply_size(sample_counts(map), 6, names, regions, series);
    pb::UpdatePayloadResponse header;
    *header.mutable_map() = reply.map();
    bound.wire += header.ByteSizeLong();
    bound.memory += header.SpaceUsedLong();
    expect_bounds(bound, reply, "series " + std::to_string(series));
  }
}

TEST(ReplySize, QueryPointBoundsTheRealReply) {
  Fixture f;
  pb::QueryPointRequest request;
  request.set_robot("puma560");
  request.mutable_direction()->set_x(1);
  request.mutable_axis()->set_z(1);
  request.mutable_payload()->set_mass_kg(1);
  for (int k = 0; k < 20; ++k) {
    auto* q = request.add_configurations();
    for (int j = 0; j < 6; ++j)
      q->add_joint_positions_rad(0.1 * (j + 1) - 0.03 * k);  // inside every joint's limits
  }
  std::size_t name_bytes = 0;
  for (int p = 0; p < 4; ++p) {
    pb::PointOfInterest* point = request.add_points();
    point->set_name("tool_point_" + std::to_string(p));
    point->mutable_position_m()->set_z(0.02 * (p + 1));
    name_bytes += point->name().size();
  }
  std::size_t region_text = 0;
  for (const char* r : {"chest", "face", "hand_fingers"}) {
    request.add_regions(r);
    region_text +=
        std::string(r).size() + safe_velocity(1.0, r, ContactType::kTransient).note.size();
  }
  pb::QueryPointResponse reply;
  f.handlers.query_point(request, reply, f.cancel, f.ticket());
  const ReplySize bound = server::query_point_reply_size(20, 4, name_bytes, 3, region_text, 6);
  const std::size_t wire = reply.ByteSizeLong();
  EXPECT_GE(bound.wire, wire);
  EXPECT_GE(bound.memory, reply.SpaceUsedLong());
  // Six velocity modes each leave room for a failure's message: looser than the map bounds.
  EXPECT_LE(bound.wire, 3 * wire + 4096);
}

TEST(ReplySize, QueryPointWithLinkPointsBoundsTheRealReply) {
  Fixture f;
  std::ifstream file(std::string(SAFETYMAP_SOURCE_DIR) +
                     "/tests/fixtures/iiwa14_primitive_collision.urdf");
  std::stringstream text;
  text << file.rdbuf();
  engine::RobotSpec spec;
  spec.name = "iiwa_reply";
  spec.urdf = text.str();
  spec.links.capsules.push_back({"iiwa_link_6", 0.06, std::nullopt});
  spec.links.capsules.push_back({"iiwa_link_7", 0.05, std::nullopt});  // its mesh is not sent
  spec.links.regions["iiwa_link_2"] = {"upper_arm_elbow"};
  f.service.register_robot(spec);
  pb::QueryPointRequest request;
  request.set_robot("iiwa_reply");
  request.mutable_direction()->set_x(1);
  request.add_regions("chest");
  for (int k = 0; k < 10; ++k) {
    auto* q = request.add_configurations();
    for (int j = 0; j < 7; ++j) q->add_joint_positions_rad(0.1 * (j + 1) - 0.05 * k);
  }
  for (int j = 0; j < 7; ++j) request.add_joint_velocities_radps(0.3 - 0.1 * j);
  pb::QueryPointResponse reply;
  f.handlers.query_point(request, reply, f.cancel, f.ticket());
  ASSERT_EQ(reply.results(0).links_size(), 5 * 32 + 4);
  const std::size_t region_text =
      5 + safe_velocity(1.0, "chest", ContactType::kTransient).note.size();
  ReplySize bound = server::query_point_reply_size(10, 0, 0, 1, region_text, 7);
  bound += server::link_points_reply_size(10, 5 * 32 + 4, 11, 17, 15);
  EXPECT_GE(bound.wire, reply.ByteSizeLong());
  EXPECT_GE(bound.memory, reply.SpaceUsedLong());
  EXPECT_LE(bound.wire, 3 * reply.ByteSizeLong() + 4096);
}

TEST(ReplySize, TimeOptimalBoundsTheRealReply) {
  Fixture f;
  pb::CheckTrajectoryRequest request;
  request.set_robot("puma560");
  const double qs[3][6] = {{0.0, 0.3, -0.5, 0.0, 0.4, 0.0},
                           {0.5, 0.5, -0.8, 0.3, 0.3, 0.2},
                           {1.2, 0.7, -1.1, 0.8, -0.1, 0.6}};
  for (int k = 0; k < 3; ++k) {
    pb::TrajectoryWaypoint* w = request.add_waypoints();
    w->set_t_s(0.8 * k);
    w->mutable_joint_positions_rad()->Add(qs[k], qs[k] + 6);
  }
  request.add_regions("chest");
  request.set_timing(pb::TRAJECTORY_TIMING_TIME_OPTIMAL);
  request.set_grid_points(400);
  request.set_output_period_s(0.002);
  request.set_acceleration_limit_all_radps2(5.0);
  pb::CheckTrajectoryResponse reply;
  f.handlers.check_trajectory(request, reply, f.cancel, f.ticket());
  ASSERT_TRUE(reply.has_time_optimal());
  std::size_t header = 4096;
  for (const std::string& w : reply.warnings()) header += w.size() + 8;
  for (const pb::CheckedPoint& p : reply.points()) {
    header += p.name().size() + 16;
    for (const std::string& r : p.regions()) header += r.size() + 8;
  }
  const pb::TimeOptimalTrajectory& t = reply.time_optimal();
  const ReplySize bound = server::time_optimal_reply_size(
      static_cast<std::size_t>(t.grid_size()), static_cast<std::size_t>(t.samples_size()),
      static_cast<std::size_t>(t.limiting_size()), 6, header, 6);
  expect_bounds(bound, reply, "TIME_OPTIMAL");
}

TEST(ReplySize, TicketsRefuseWhatDoesNotFitAndGiveBackWhatTheyHeld) {
  server::AdmissionLimits limits;
  limits.call_bytes = 64 << 20;
  limits.caller_bytes = 16 << 20;
  Admission admission(limits);
  {
    Admission::Ticket a, b;
    admission.open(a, "alice");
    admission.open(b, "alice");
    a.reserve(10 << 20, "first");
    EXPECT_EQ(admission.in_use(), std::size_t{10} << 20);
    try {
      b.reserve(10 << 20, "second");
      ADD_FAILURE() << "over the caller's share";
    } catch (const server::LimitExceeded& e) {
      EXPECT_NE(
          std::string(e.what()).find(
              "second needs up to 10.0 MiB of memory; 10.0 MiB of the 16.0 MiB for one caller"),
          std::string::npos)
          << e.what();
    }
    b.reserve(6 << 20, "third");  // just fits
  }
  EXPECT_EQ(admission.in_use(), 0u);  // both tickets gave theirs back
  // Large calls leave an eighth of the budget to small ones.
  std::vector<std::unique_ptr<Admission::Ticket>> large;
  for (int i = 0; i < 4; ++i) {
    large.push_back(std::make_unique<Admission::Ticket>());
    admission.open(*large.back(), "caller" + std::to_string(i));
    large.back()->reserve(14 << 20, "large");
  }
  Admission::Ticket more, small;
  admission.open(more, "caller9");
  EXPECT_THROW(more.reserve(2 << 20, "large"), server::LimitExceeded);  // 58 MiB > 56 MiB
  admission.open(small, "caller10");
  small.reserve(1 << 20, "small");
  EXPECT_EQ(admission.in_use(), std::size_t{57} << 20);
}

}  // namespace
}  // namespace safetymap::testing
