// Many readers and several writers at once against the real server, plus a second process
// (this test) writing to the same database file: no call fails (in particular no SQLITE_BUSY /
// "database is locked" reaches a client), and every answer equals the single-client answer.
#include <gmock/gmock.h>
#include <google/protobuf/util/message_differencer.h>

#include <mutex>

#include "fault_support.hpp"
#include "rpc/status_name.hpp"

namespace safetymap::testing {
namespace {

using google::protobuf::util::MessageDifferencer;

constexpr int kReaders = 16;
constexpr int kWriters = 4;
constexpr int kRounds = 3;  // register, build, delete per writer and round
constexpr int kMinReadsPerReader = 24;
constexpr std::int64_t kWriterSamples = 1500;

std::shared_ptr<grpc::Channel> own_connection(const ServerProcess& server) {
  grpc::ChannelArguments arguments;
  arguments.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);  // no connection sharing
  arguments.SetMaxReceiveMessageSize(64 << 20);
  return grpc::CreateCustomChannel(server.address(), grpc::InsecureChannelCredentials(), arguments);
}

std::string writer_robot(int writer, int round) {
  return "writer" + std::to_string(writer) + "_round" + std::to_string(round);
}
std::uint64_t writer_seed(int writer, int round) {
  return 100 + 10 * writer + round;
}

// The read requests and their single-client answers.
struct Reads {
  pb::GetMapRequest get_map;
  pb::GetMapResponse get_map_answer;
  pb::UpdatePayloadRequest payload;
  pb::UpdatePayloadResponse payload_answer;
  pb::QueryPointRequest query;
  pb::QueryPointResponse query_answer;
  pb::GetRobotRequest get_robot;
  pb::GetRobotResponse get_robot_answer;
  pb::ListMapsRequest list_maps;
  pb::ListMapsResponse list_maps_answer;
  pb::Robot puma_listed;  // puma560's ListRobots entry (writers never touch it)
};

// puma560's entry in a ListRobots answer, or nullptr.
const pb::Robot* find_puma(const pb::ListRobotsResponse& answer) {
  for (const pb::Robot& robot : answer.robots()) {
    if (robot.name() == "puma560") return &robot;
  }
  return nullptr;
}

Reads reference_reads(pb::SafetyMap::Stub& stub, std::int64_t map_id) {
  Reads r;
  r.get_map.mutable_map()->set_map_id(map_id);
  for (int c = 0; c < 4; ++c) r.get_map.add_cuboids(c);
  r.get_map.add_regions("hand_fingers");
  EXPECT_TRUE(stub.GetMap(context().get(), r.get_map, &r.get_map_answer).ok());

  r.payload.mutable_map()->set_map_id(map_id);
  r.payload.mutable_payload()->set_mass_kg(2.0);
  r.payload.add_cuboids(1);
  r.payload.set_velocities(true);
  EXPECT_TRUE(stub.UpdatePayload(context().get(), r.payload, &r.payload_answer).ok());

  r.query.set_robot("puma560");
  for (int k = 0; k < 4; ++k) {
    auto* q = r.query.add_configurations()->mutable_joint_positions_rad();
    for (double v : {0.1 * k, 0.6, -0.5, 0.3, 0.2 * k, 0.1}) q->Add(v);
  }
  r.query.mutable_direction()->set_y(1.0);
  EXPECT_TRUE(stub.QueryPoint(context().get(), r.query, &r.query_answer).ok());

  r.get_robot.set_robot("puma560");
  EXPECT_TRUE(stub.GetRobot(context().get(), r.get_robot, &r.get_robot_answer).ok());
  r.list_maps.set_robot("puma560");
  EXPECT_TRUE(stub.ListMaps(context().get(), r.list_maps, &r.list_maps_answer).ok());
  pb::ListRobotsResponse robots;
  EXPECT_TRUE(stub.ListRobots(context().get(), pb::ListRobotsRequest(), &robots).ok());
  if (const pb::Robot* puma = find_puma(robots)) r.puma_listed = *puma;
  return r;
}

// One read (chosen by n) compared with the reference; returns "" or what went wrong.
std::string read_once(pb::SafetyMap::Stub& stub, const Reads& r, int n) {
  const auto check = [](const char* method, const grpc::Status& status,
                        const google::protobuf::Message& got,
                        const google::protobuf::Message& want) -> std::string {
    if (!status.ok()) {
      return std::string(method) + ": " + rpc::status_code_name(status.error_code()) + " " +
             status.error_message();
    }
    return MessageDifferencer::Equals(got, want) ? "" : std::string(method) + ": wrong answer";
  };
  switch (n % 6) {
    case 0: {
      pb::GetMapResponse got;
      return check("GetMap", stub.GetMap(context().get(), r.get_map, &got), got, r.get_map_answer);
    }
    case 1: {
      pb::UpdatePayloadResponse got;
      return check("UpdatePayload", stub.UpdatePayload(context().get(), r.payload, &got), got,
                   r.payload_answer);
    }
    case 2: {
      pb::QueryPointResponse got;
      return check("QueryPoint", stub.QueryPoint(context().get(), r.query, &got), got,
                   r.query_answer);
    }
    case 3: {
      pb::GetRobotResponse got;
      return check("GetRobot", stub.GetRobot(context().get(), r.get_robot, &got), got,
                   r.get_robot_answer);
    }
    case 4: {
      pb::ListMapsResponse got;
      return check("ListMaps", stub.ListMaps(context().get(), r.list_maps, &got), got,
                   r.list_maps_answer);
    }
    default: {  // robots are registered and deleted meanwhile: puma560's entry must not change
      pb::ListRobotsResponse got;
      const grpc::Status status = stub.ListRobots(context().get(), pb::ListRobotsRequest(), &got);
      const pb::Robot* puma = find_puma(got);
      if (status.ok() && puma == nullptr) return "ListRobots: puma560 missing";
      return check("ListRobots", status, status.ok() ? *puma : r.puma_listed, r.puma_listed);
    }
  }
}

TEST(Writers, ReadersAndWritersAtOnceSeeNoBusyErrorAndCorrectAnswers) {
  TempDir dir;
  const std::string db = dir.file("writers.db");

  // Single-client answers of every writer's build, from a server of its own.
  std::map<std::string, std::string> want_checksum;
  {
    TempDir reference_dir;
    ServerProcess reference(reference_dir, reference_dir.file("reference.db"),
                            {"--no-shipped-robots"});
    auto stub = reference.stub();
    for (int w = 0; w < kWriters; ++w) {
      ASSERT_TRUE(register_robot(*stub, "planar" + std::to_string(w), planar_urdf(w)).ok());
      for (int round = 0; round < kRounds; ++round) {
        const BuildRun run = build(*stub, "planar" + std::to_string(w),
                                   small_map(kWriterSamples, writer_seed(w, round)));
        ASSERT_TRUE(run.status.ok()) << run.status.error_message();
        want_checksum[writer_robot(w, round)] = run.result.map().checksum();
      }
    }
  }

  ServerProcess server(dir, db, {"--threads", "8", "--build-threads", "1"});
  auto setup = server.stub();
  const BuildRun base = build(*setup, "puma560", small_map(1500, 1));
  ASSERT_TRUE(base.status.ok()) << base.status.error_message();
  const Reads reads = reference_reads(*setup, base.result.map().map_id());

  std::mutex mutex;
  std::vector<std::string> failures;
  const auto fail = [&](const std::string& what) {
    std::lock_guard lock(mutex);
    failures.push_back(what);
  };
  std::atomic<int> writers_left{kWriters};
  std::atomic<int> reads_done{0}, writes_done{0}, external_writes{0};

  std::vector<std::thread> threads;
  for (int w = 0; w < kWriters; ++w) {
    threads.emplace_back([&, w] {
      auto stub = pb::SafetyMap::NewStub(own_connection(server));
      for (int round = 0; round < kRounds; ++round) {
        const std::string name = writer_robot(w, round);
        grpc::Status status = register_robot(*stub, name, planar_urdf(w));
        if (!status.ok()) fail("RegisterRobot " + name + ": " + status.error_message());
        const BuildRun run = build(*stub, name, small_map(kWriterSamples, writer_seed(w, round)));
        if (!run.status.ok()) {
          fail("BuildMap " + name + ": " + run.status.error_message());
        } else if (run.result.map().checksum() != want_checksum[name] || run.result.from_cache()) {
          fail("BuildMap " + name + ": not the single-client map");
        }
        pb::DeleteRobotRequest request;
        request.set_robot(name);
        pb::DeleteRobotResponse deleted;
        status = stub->DeleteRobot(context().get(), request, &deleted);
        if (!status.ok())
          fail("DeleteRobot " + name + ": " + status.error_message());
        else if (deleted.maps_deleted() != 1)
          fail("DeleteRobot " + name + ": maps_deleted");
        writes_done += 3;
      }
      --writers_left;
    });
  }
  for (int i = 0; i < kReaders; ++i) {
    threads.emplace_back([&, i] {
      auto stub = pb::SafetyMap::NewStub(own_connection(server));
      for (int n = i; writers_left > 0 || n - i < kMinReadsPerReader; ++n) {
        const std::string failure = read_once(*stub, reads, n);
        if (!failure.empty()) fail(failure);
        ++reads_done;
      }
    });
  }
  // This process writes to the same file meanwhile, so the server's writes queue on SQLite's
  // file lock too (BEGIN IMMEDIATE with the busy timeout), not only on its own mutex. It pauses
  // after each write: SQLite's lock is not fair, and a process that takes it back at once, over
  // and over, can starve other processes past any busy timeout (docs/reliability.md).
  threads.emplace_back([&] {
    storage::SqliteStore other(db);
    const auto pause = [] { std::this_thread::sleep_for(std::chrono::milliseconds(25)); };
    for (int k = 0; writers_left > 0; ++k) {
      try {
        storage::NewRobot robot{"external" + std::to_string(k), planar_urdf(100 + k), "b", "l2",
                                "{}"};
        const std::int64_t id = other.put_robot(robot).id;
        pause();
        other.delete_robot(id);
        pause();
        external_writes += 2;
      } catch (const std::exception& e) {
        fail(std::string("external writer: ") + e.what());
        return;
      }
    }
  });
  for (std::thread& t : threads) t.join();

  EXPECT_THAT(failures, ::testing::IsEmpty());
  EXPECT_EQ(writes_done, kWriters * kRounds * 3);
  EXPECT_GE(reads_done, kReaders * kMinReadsPerReader);
  EXPECT_GT(external_writes, 0);
  // The writers cleaned up after themselves; the file is healthy and the base map intact.
  const auto maps = listed_maps(*setup);
  EXPECT_EQ(maps.size(), 1u);
  EXPECT_EQ(verify_maps(db, maps), "");
  EXPECT_EQ(integrity_check(db), "ok");
  for (const char* line : {"database is locked", "SQLITE_BUSY", "storage (busy)"}) {
    EXPECT_THAT(server.log(), ::testing::Not(::testing::HasSubstr(line)));
  }
  std::printf("reads %d, server writes %d, external writes %d\n", reads_done.load(),
              writes_done.load(), external_writes.load());
}

}  // namespace
}  // namespace safetymap::testing
