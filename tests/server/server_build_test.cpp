// BuildMap over gRPC: progress then the result, the answer from the store for a map that
// exists, and cancellation or a deadline that stops the build and stores nothing.
#include <gmock/gmock.h>

#include "core/biomech/iso_ts_15066.hpp"

#include "server_harness.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;

class Build : public ::testing::Test {
 protected:
  TempDir dir_;
  // One build thread: the tests share two cores with others.
  ServerProcess server_{dir_, dir_.file("build.db"), {"--build-threads", "1"}};
  std::unique_ptr<pb::SafetyMap::Stub> stub_ = server_.stub();

  // Whether a map with these parameters is stored (GetMap by lookup never builds).
  bool stored(const pb::MapParameters& params) {
    pb::GetMapRequest request;
    request.mutable_map()->mutable_lookup()->set_robot("puma560");
    *request.mutable_map()->mutable_lookup()->mutable_params() = params;
    request.add_cuboids(0);
    pb::GetMapResponse response;
    const grpc::Status status = stub_->GetMap(context().get(), request, &response);
    EXPECT_TRUE(status.ok() || status.error_code() == grpc::StatusCode::FAILED_PRECONDITION)
        << status.error_message();
    return status.ok();
  }

  // Waits until the server's log holds `text` (the call's line is written when it ends).
  bool log_shows(const std::string& text, double seconds) {
    const auto until =
        Clock::now() + std::chrono::milliseconds(static_cast<long long>(seconds * 1000));
    while (Clock::now() < until) {
      if (server_.log().find(text) != std::string::npos) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }
};

TEST_F(Build, StreamsProgressThenTheResultAndAnswersFromTheStoreNext) {
  const pb::MapParameters params = small_map(20000, 3);
  const BuildRun first = build(*stub_, "puma560", params);
  ASSERT_TRUE(first.status.ok()) << first.status.error_message();
  ASSERT_GE(first.messages.size(), 3u);
  double last = -1;
  for (std::size_t i = 0; i + 1 < first.messages.size(); ++i) {
    ASSERT_TRUE(first.messages[i].has_progress());
    EXPECT_GE(first.messages[i].progress().fraction(), last);
    last = first.messages[i].progress().fraction();
  }
  EXPECT_LE(last, 1.0);
  ASSERT_TRUE(first.messages.back().has_result());
  EXPECT_FALSE(first.result.from_cache());
  EXPECT_EQ(first.result.map().sample_count(), 20000);
  EXPECT_GT(first.result.map().cuboid_count(), 10);
  EXPECT_EQ(first.result.map().params().seed(), 3u);
  EXPECT_EQ(first.result.map().params().directions_size(), 6);

  const BuildRun second = build(*stub_, "puma560", params);
  ASSERT_TRUE(second.status.ok());
  EXPECT_TRUE(second.result.from_cache());
  // A stored map is answered with its result alone: no progress for work that is not done.
  ASSERT_EQ(second.messages.size(), 1u);
  EXPECT_TRUE(second.messages.back().has_result());
  EXPECT_EQ(second.result.map().map_id(), first.result.map().map_id());
  EXPECT_EQ(second.result.map().checksum(), first.result.map().checksum());
}

TEST_F(Build, CancellingTheCallStopsTheBuildAndStoresNothing) {
  const pb::MapParameters params = small_map(200000, 11);  // about 20 s on one thread
  pb::BuildMapRequest request;
  request.set_robot("puma560");
  *request.mutable_params() = params;
  grpc::ClientContext c;
  auto reader = stub_->BuildMap(&c, request);
  pb::BuildMapResponse message;
  ASSERT_TRUE(reader->Read(&message));
  EXPECT_TRUE(message.has_progress());
  const auto cancelled_at = Clock::now();
  c.TryCancel();
  while (reader->Read(&message)) {
  }
  EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::CANCELLED);
  // The server stops building promptly (its log line is written when the build has ended).
  EXPECT_TRUE(log_shows("method=BuildMap", 5.0)) << server_.log();
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - cancelled_at).count(), 5.0);
  EXPECT_THAT(server_.log(), HasSubstr("status=CANCELLED"));
  EXPECT_FALSE(stored(params));
  pb::ListMapsResponse maps;
  ASSERT_TRUE(stub_->ListMaps(context().get(), {}, &maps).ok());
  EXPECT_EQ(maps.maps_size(), 0);
}

TEST_F(Build, ADeadlineStopsTheBuildAndStoresNothing) {
  const pb::MapParameters params = small_map(200000, 12);
  const BuildRun run = build(*stub_, "puma560", params, 0.5);
  EXPECT_EQ(run.status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_TRUE(log_shows("status=DEADLINE_EXCEEDED", 5.0)) << server_.log();
  EXPECT_FALSE(stored(params));
  // The server is still answering.
  const BuildRun small = build(*stub_, "puma560", small_map(500, 12));
  EXPECT_TRUE(small.status.ok()) << small.status.error_message();
}

TEST_F(Build, RefinedMapHasARefiningPhaseItsOwnIdentityAndRefinedCells) {
  pb::MapParameters plain = small_map(1500, 21);
  plain.add_directions()->set_x(1);
  plain.add_directions()->set_z(1);
  pb::MapParameters refined = plain;
  refined.mutable_refine()->set_enabled(true);  // every cuboid
  refined.mutable_refine()->set_starts(1);
  const BuildRun run = build(*stub_, "puma560", refined);
  ASSERT_TRUE(run.status.ok()) << run.status.error_message();
  std::vector<pb::BuildPhase> phases;
  for (const pb::BuildMapResponse& m : run.messages) {
    if (m.has_progress()) phases.push_back(m.progress().phase());
  }
  ASSERT_FALSE(phases.empty());
  EXPECT_EQ(phases.front(), pb::BUILD_PHASE_SAMPLING);
  EXPECT_EQ(phases.back(), pb::BUILD_PHASE_REFINING);
  EXPECT_TRUE(std::is_sorted(phases.begin(), phases.end()));
  const pb::MapInfo& info = run.result.map();
  EXPECT_TRUE(info.params().refine().enabled());
  EXPECT_EQ(info.params().refine().starts(), 1);
  EXPECT_EQ(info.params().refine().cuboids_size(), 0);

  const BuildRun unrefined = build(*stub_, "puma560", plain);
  ASSERT_TRUE(unrefined.status.ok()) << unrefined.status.error_message();
  EXPECT_NE(unrefined.result.map().map_id(), info.map_id());
  EXPECT_FALSE(unrefined.result.map().params().has_refine());

  // GetMap by lookup finds the refined map; every cell carries its refined ranges and the ISO
  // figures use them.
  pb::GetMapRequest get;
  get.mutable_map()->mutable_lookup()->set_robot("puma560");
  *get.mutable_map()->mutable_lookup()->mutable_params() = refined;
  get.add_regions("chest");
  pb::GetMapResponse map;
  ASSERT_TRUE(stub_->GetMap(context().get(), get, &map).ok());
  EXPECT_EQ(map.map().map_id(), info.map_id());
  ASSERT_EQ(map.cuboids_size(), info.cuboid_count());
  for (const pb::Cuboid& cuboid : map.cuboids()) {
    for (const pb::DirectionCell& cell : cuboid.directions()) {
      ASSERT_TRUE(cell.has_refined());
      const pb::RefinedRanges& r = cell.refined();
      EXPECT_GE(r.reflected_mass_max_kg().refined(), cell.reflected_mass_kg().max());
      EXPECT_EQ(r.reflected_mass_max_kg().sampled(), cell.reflected_mass_kg().max());
      EXPECT_LE(r.reflected_mass_min_kg().refined(), cell.reflected_mass_kg().min());
      EXPECT_GE(r.omega_free_max_mps().refined(), cell.omega_free_mps().max());
      EXPECT_EQ(r.reflected_mass_max_kg().joint_positions_rad_size(), 6);
      ASSERT_EQ(cell.regions_size(), 1);
      EXPECT_TRUE(cell.regions(0).refined());
      EXPECT_EQ(cell.regions(0).safe_velocity_mps().min(),
                safe_velocity(r.reflected_mass_max_kg().refined(), "chest", ContactType::kTransient)
                    .v_max_m_per_s);
    }
  }
  pb::GetMapRequest plain_get = get;
  *plain_get.mutable_map()->mutable_lookup()->mutable_params() = plain;
  ASSERT_TRUE(stub_->GetMap(context().get(), plain_get, &map).ok());
  EXPECT_FALSE(map.cuboids(0).directions(0).has_refined());
  EXPECT_FALSE(map.cuboids(0).directions(0).regions(0).refined());
}

TEST_F(Build, RefinementAndSeriesErrorsNameTheField) {
  pb::MapParameters params = small_map(500, 22);
  params.mutable_refine()->add_cuboids(1);
  BuildRun run = build(*stub_, "puma560", params);
  EXPECT_EQ(run.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(run.status.error_message(),
            "refine: cuboids or starts given but refine.enabled is false");
  params.mutable_refine()->set_enabled(true);
  params.mutable_refine()->set_starts(0);
  run = build(*stub_, "puma560", params);
  EXPECT_EQ(run.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(run.status.error_message(), "refine_starts = 0 must be 1 to 64");
  params.mutable_refine()->set_starts(2);
  params.mutable_refine()->set_cuboids(0, 99999);
  run = build(*stub_, "puma560", params);
  EXPECT_EQ(run.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(run.status.error_message(), HasSubstr("refine_cuboids: cuboid 99999 does not exist"));

  // Series: whole cells within the limit, refused over it.
  run = build(*stub_, "puma560", small_map(500, 22));
  ASSERT_TRUE(run.status.ok());
  pb::GetMapRequest get;
  get.mutable_map()->set_map_id(run.result.map().map_id());
  get.add_cuboids(0);
  get.add_directions(2);
  get.set_series_limit(1000);
  pb::GetMapResponse map;
  ASSERT_TRUE(stub_->GetMap(context().get(), get, &map).ok());
  const std::int64_t count = map.cuboids(0).sample_count();
  EXPECT_EQ(map.cuboids(0).directions(0).sample_reflected_mass_kg_size(), count);
  EXPECT_EQ(map.cuboids(0).directions(0).sample_omega_free_mps_size(), count);
  get.set_series_limit(0);
  ASSERT_TRUE(stub_->GetMap(context().get(), get, &map).ok());
  EXPECT_EQ(map.cuboids(0).directions(0).sample_reflected_mass_kg_size(), 0);
  get.clear_cuboids();  // every cuboid: 500 samples in one direction
  get.set_series_limit(499);
  grpc::Status status = stub_->GetMap(context().get(), get, &map);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_EQ(
      status.error_message(),
      "series: the selected cells hold 500 samples, more than series_limit = 499; choose fewer "
      "cuboids or directions");
  get.set_series_limit(-1);
  status = stub_->GetMap(context().get(), get, &map);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(status.error_message(), "series_limit = -1 must be >= 0");

  pb::UpdatePayloadRequest update;
  update.mutable_map()->set_map_id(run.result.map().map_id());
  update.mutable_payload()->set_mass_kg(1.0);
  update.add_points()->mutable_position_m()->set_z(0.1);
  update.set_series_limit(999);  // 500 samples x (tip + 1 point) in one direction
  update.add_directions(0);
  pb::UpdatePayloadResponse payload;
  status = stub_->UpdatePayload(context().get(), update, &payload);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(status.error_message(), HasSubstr("hold 1000 samples, more than series_limit = 999"));
  update.set_series_limit(1000);
  ASSERT_TRUE(stub_->UpdatePayload(context().get(), update, &payload).ok());
  EXPECT_EQ(payload.cells(0).points(1).sample_mass_kg_size(), payload.cells(0).count());
}

}  // namespace
}  // namespace safetymap::testing
