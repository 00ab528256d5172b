// Many clients at once, each on its own connection, mixing queries, map reads, payloads and
// builds (several of the same map): every call answered, every answer right; on every backend.
#include <gmock/gmock.h>

#include <map>
#include <mutex>

#include "engine/service.hpp"
#include "rpc/convert.hpp"
#include "server_harness.hpp"
#include "storage/sqlite/sqlite_store.hpp"
#include "tests/storage/backends.hpp"

namespace safetymap::testing {
namespace {

constexpr int kClients = 20;
constexpr int kCallsPerClient = 15;

std::shared_ptr<grpc::Channel> own_connection(const ServerProcess& server) {
  grpc::ChannelArguments arguments;
  arguments.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);  // no connection sharing
  return grpc::CreateCustomChannel(server.address(), grpc::InsecureChannelCredentials(), arguments);
}

// On SQLite and on PostgreSQL (where builds of the same map also take the build claim).
class Concurrency : public storage::test::BackendTest {};
SAFETYMAP_ON_EVERY_BACKEND(Concurrency);

TEST_P(Concurrency, SixteenAndMoreClientsMixingQueriesAndBuilds) {
  TempDir dir;
  ServerProcess server(dir, db_->spec(), {"--build-threads", "1"});
  const BuildRun base = build(*server.stub(), "puma560", small_map(2000, 1));
  ASSERT_TRUE(base.status.ok());
  const std::int64_t map_id = base.result.map().map_id();

  // The reference answers, in-process.
  storage::SqliteStore store(":memory:");
  engine::Service reference(store);
  reference.register_shipped_robots();
  const std::int64_t puma = reference.robot("puma560").record.id;
  std::vector<VecX> qs;
  std::vector<double> want_mass;
  engine::QueryRequest query;
  query.u = Vec3(0, 1, 0);
  query.payload = Payload{2.0, Vec3(0.05, 0.01, 0.015), Vec3(0.2, 0.3, 0.4).asDiagonal(), {}};
  for (int k = 0; k < 8; ++k) {
    VecX q(6);
    q << 0.1 * k, 0.5, -0.4 - 0.05 * k, 0.3, 0.2 * k, 0.1;
    qs.push_back(q);
    want_mass.push_back(reference.query(puma, q, query).tip_mass.mass_kg);
  }

  std::mutex mutex;
  std::map<std::uint64_t, std::set<std::string>> built;  // seed -> map id and checksum seen
  std::atomic<int> ok{0}, failed{0}, wrong{0};
  std::vector<std::string> failures;
  auto fail = [&](const std::string& what) {
    ++failed;
    std::lock_guard lock(mutex);
    failures.push_back(what);
  };

  std::vector<std::thread> clients;
  for (int i = 0; i < kClients; ++i) {
    clients.emplace_back([&, i] {
      auto stub = pb::SafetyMap::NewStub(own_connection(server));
      for (int call = 0; call < kCallsPerClient; ++call) {
        const int kind = (i + call) % 5;
        if (kind == 0 && call < 3) {  // builds: three maps, each asked for by several clients
          const std::uint64_t seed = 100 + static_cast<std::uint64_t>((i + call) % 3);
          const BuildRun run = build(*stub, "puma560", small_map(3000, seed));
          if (!run.status.ok()) {
            fail("BuildMap: " + run.status.error_message());
            continue;
          }
          if (run.result.map().sample_count() != 3000) ++wrong;
          std::lock_guard lock(mutex);
          built[seed].insert(std::to_string(run.result.map().map_id()) + ":" +
                             run.result.map().checksum());
        } else if (kind == 1) {
          pb::GetMapRequest request;
          request.mutable_map()->set_map_id(map_id);
          request.add_cuboids(call % 10);
          request.add_regions("hand_fingers");
          pb::GetMapResponse response;
          const grpc::Status st = stub->GetMap(context().get(), request, &response);
          if (!st.ok()) {
            fail("GetMap: " + st.error_message());
            continue;
          }
          if (response.cuboids_size() != 1 || response.cuboids(0).directions_size() != 6) ++wrong;
        } else if (kind == 2) {
          pb::UpdatePayloadRequest request;
          request.mutable_map()->set_map_id(map_id);
          rpc::to_proto(*query.payload, request.mutable_payload());
          request.add_cuboids(call % 10);
          pb::UpdatePayloadResponse response;
          const grpc::Status st = stub->UpdatePayload(context().get(), request, &response);
          if (!st.ok()) {
            fail("UpdatePayload: " + st.error_message());
            continue;
          }
          if (response.cells_size() != 6 || response.mass_matrix_evaluations() != 0) ++wrong;
        } else {
          const int k = (i * 7 + call) % 8;
          pb::QueryPointRequest request;
          request.set_robot(call % 2 ? "puma560" : "1");
          request.add_configurations()->mutable_joint_positions_rad()->Add(qs[k].data(),
                                                                           qs[k].data() + 6);
          rpc::to_proto(query.u, request.mutable_direction());
          rpc::to_proto(*query.payload, request.mutable_payload());
          pb::QueryPointResponse response;
          const grpc::Status st = stub->QueryPoint(context().get(), request, &response);
          if (!st.ok()) {
            fail("QueryPoint: " + st.error_message());
            continue;
          }
          if (response.results(0).tip().reflected_mass().mass_kg() != want_mass[k]) ++wrong;
        }
        ++ok;
      }
    });
  }
  for (std::thread& t : clients) t.join();
  EXPECT_EQ(failed, 0) << ::testing::PrintToString(failures);
  EXPECT_EQ(wrong, 0);
  EXPECT_EQ(ok + failed, kClients * kCallsPerClient);
  for (const auto& [seed, seen] : built)
    EXPECT_EQ(seen.size(), 1u) << "seed " << seed;  // one map each
  EXPECT_EQ(built.size(), 3u);
  pb::ListMapsResponse maps;
  ASSERT_TRUE(server.stub()->ListMaps(context().get(), {}, &maps).ok());
  EXPECT_EQ(maps.maps_size(), 4);
}

}  // namespace
}  // namespace safetymap::testing
