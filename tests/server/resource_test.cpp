// No request can exhaust safetymapd: each class of resource attack against the real server,
// with the server's resident memory read from /proc and held to the documented budget
// (docs/reliability.md, "Memory and fairness"): compressed requests and gzip bombs, replies
// amplified by repeated ids or many points and regions, heavy calls that are cancelled, clients
// that never read their replies, memory kept after calls, heavy calls of one caller against
// another's.
#include <gmock/gmock.h>

#include <fstream>
#include <future>
#include <iostream>
#include <regex>

#include "metrics_scrape.hpp"
#include "proc_memory.hpp"
#include "server_harness.hpp"
#include "tests/support/sanitized_build.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;

constexpr std::size_t kMiB = std::size_t{1} << 20;

// The calls' memory, small enough that the attacks below would exceed it many times over:
// 256 MiB for calls (--max-memory less --map-cache-bytes), an eighth of it per caller.
const std::vector<std::string> kSmallBudget = {"--max-memory",        std::to_string(512 * kMiB),
                                               "--map-cache-bytes",   std::to_string(256 * kMiB),
                                               "--max-caller-memory", std::to_string(32 * kMiB)};
// What the server may hold besides the budget: code, gRPC's threads and buffers, the map cache
// in use (the maps here are small), glibc's free lists; under AddressSanitizer also its
// quarantine of freed memory (256 MiB by default) and its shadow.
constexpr std::size_t kOverhead = (kAddressSanitizedBuild ? 640 : 192) * kMiB;
// How much a refused or finished call may leave behind.
constexpr std::size_t kSlack = (kAddressSanitizedBuild ? 512 : 64) * kMiB;

// The server's peak resident memory against its whole budget (the default --max-memory).
void expect_peak_within(const ServerProcess& server,
                        std::size_t max_memory = std::size_t{4} << 30) {
  const std::size_t peak = proc_bytes(server.pid(), "VmHWM");
  EXPECT_LT(peak, max_memory + kOverhead) << "peak " << peak / kMiB << " MiB";
}

std::vector<std::string> with(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

void expect_code(const grpc::Status& status, grpc::StatusCode code, const std::string& needle) {
  EXPECT_EQ(status.error_code(), code) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr(needle));
}

std::int64_t build_map(const ServerProcess& server, std::int64_t samples, std::uint64_t seed = 1) {
  auto stub = server.stub();
  const BuildRun run = build(*stub, "puma560", small_map(samples, seed), 600);
  EXPECT_TRUE(run.status.ok()) << run.status.error_message();
  return run.result.map().map_id();
}

// UpdatePayload of a 2 kg payload on map `map_id` with `points` points of interest `spacing_m`
// apart along the tip's z axis.
pb::UpdatePayloadRequest payload_with_points(std::int64_t map_id, int points, double spacing_m) {
  pb::UpdatePayloadRequest request;
  request.mutable_map()->set_map_id(map_id);
  request.mutable_payload()->set_mass_kg(2);
  for (int p = 0; p < points; ++p) request.add_points()->mutable_position_m()->set_z(spacing_m * p);
  return request;
}

// Compressed requests are refused at their headers, before a byte of them is inflated: gzip and
// deflate from gRPC's own client, a 48 MiB URDF packed into 48 KiB.
TEST(Resources, CompressedRequestsAreRefusedBeforeTheyAreInflated) {
  TempDir dir;
  ServerProcess server(dir, dir.file("bomb.db"), kSmallBudget);
  auto stub = server.stub();
  pb::RegisterRobotRequest bomb;
  bomb.set_name("bomb");
  bomb.set_urdf(std::string(48 * kMiB, ' '));
  const std::size_t rss_before = proc_bytes(server.pid(), "VmRSS");
  for (const auto& [algorithm, name] :
       {std::pair{GRPC_COMPRESS_GZIP, "gzip"}, std::pair{GRPC_COMPRESS_DEFLATE, "deflate"}}) {
    for (int k = 0; k < 4; ++k) {
      auto c = context(60);
      c->set_compression_algorithm(algorithm);
      pb::RegisterRobotResponse response;
      expect_code(stub->RegisterRobot(c.get(), bomb, &response), grpc::StatusCode::UNIMPLEMENTED,
                  std::string("Compression algorithm '") + name + "' is disabled");
    }
  }
  const std::size_t peak = proc_bytes(server.pid(), "VmHWM");
  EXPECT_LT(peak, rss_before + kSlack)
      << "peak " << peak / kMiB << " MiB, before " << rss_before / kMiB;
  // The same request uncompressed is over --max-request-bytes (8 MiB), refused before it is parsed.
  auto plain = context(60);
  pb::RegisterRobotResponse response;
  expect_code(stub->RegisterRobot(plain.get(), bomb, &response),
              grpc::StatusCode::RESOURCE_EXHAUSTED, "Received message larger than max");
  // The server still answers.
  pb::ListRobotsResponse robots;
  auto c = context(10);
  EXPECT_TRUE(stub->ListRobots(c.get(), pb::ListRobotsRequest(), &robots).ok());
  EXPECT_EQ(robots.robots_size(), 3);
}

// 20 requests of 1.9 MB of gzip that inflate to 2 GB each, sent without a token to a server that
// has tokens on: each is refused at its headers (UNIMPLEMENTED), and the server does not grow.
// tests/server/compressed_bomb.py stops at the first one refused otherwise (the server inflated
// it: 2 GB).
TEST(Resources, GzipBombsWithoutATokenDoNotGrowTheServer) {
  TempDir dir;
  const std::string tokens = dir.file("tokens");
  { std::ofstream(tokens) << "reader reader-token-0123456789abcdef\n"; }
  std::filesystem::permissions(
      tokens, std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
  ServerProcess server(dir, dir.file("gzip.db"), with(kSmallBudget, {"--tokens-file", tokens}));
  const std::size_t rss_before = proc_bytes(server.pid(), "VmRSS");
  const std::string out = dir.file("bomb.out");
  const std::string command = "/usr/bin/python3 " + std::string(SAFETYMAP_SOURCE_DIR) +
                              "/tests/server/compressed_bomb.py " + std::to_string(server.port()) +
                              " 20 2000000000 >" + out + " 2>&1";
  ASSERT_EQ(std::system(command.c_str()), 0) << read_text(out);
  const std::string report = read_text(out);
  std::cout << report;
  const std::regex packed("packed=([0-9]+) inflated=2000000000");
  std::smatch m;
  ASSERT_TRUE(std::regex_search(report, m, packed)) << report;
  const std::size_t packed_bytes = std::stoull(m[1]);
  EXPECT_LT(packed_bytes, 2'000'000u);
  const std::regex answer("status=([^ ]*) message=([^\n]*) wire=[0-9]+");
  int refused = 0;
  for (auto it = std::sregex_iterator(report.begin(), report.end(), answer);
       it != std::sregex_iterator(); ++it) {
    const std::smatch& line = *it;
    EXPECT_EQ(line[1].str(), "12") << line.str();  // UNIMPLEMENTED
    EXPECT_EQ(line[2].str(), "Compression algorithm 'gzip' is disabled.");
    ++refused;
  }
  EXPECT_EQ(refused, 20) << report;
  const std::size_t peak = proc_bytes(server.pid(), "VmHWM");
  const std::size_t after = proc_bytes(server.pid(), "VmRSS");
  std::cout << "RSS before " << rss_before / kMiB << " MiB, peak " << peak / kMiB << " MiB, after "
            << after / kMiB << " MiB\n";
  EXPECT_LT(peak, rss_before + kSlack);
  EXPECT_LT(after, rss_before + kSlack);
  EXPECT_EQ(server.health_status(), health::HealthCheckResponse::SERVING);
}

TEST(Resources, AmplifiedRepliesAreRefusedBeforeTheyAreComputed) {
  TempDir dir;
  ServerProcess server(dir, dir.file("amplify.db"),
                       with(kSmallBudget, {"--max-message-bytes", std::to_string(16 * kMiB)}));
  const std::int64_t map_id = build_map(server, 20000);
  auto stub = server.stub();
  const std::size_t rss_before = proc_bytes(server.pid(), "VmRSS");

  // Repeated ids would repeat their part of the reply.
  pb::GetMapRequest repeated;
  repeated.mutable_map()->set_map_id(map_id);
  for (int i = 0; i < 4000; ++i) repeated.add_cuboids(0);
  pb::GetMapResponse map_reply;
  auto c1 = context(30);
  expect_code(stub->GetMap(c1.get(), repeated, &map_reply), grpc::StatusCode::INVALID_ARGUMENT,
              "cuboids[1] = 0 repeats cuboids[0]");
  pb::GetMapRequest regions;
  regions.mutable_map()->set_map_id(map_id);
  regions.add_regions("chest");
  regions.add_regions("chest");
  auto c2 = context(30);
  expect_code(stub->GetMap(c2.get(), regions, &map_reply), grpc::StatusCode::INVALID_ARGUMENT,
              "regions[1] = 'chest' repeats regions[0]");

  // Every cuboid and direction, 64 points, twelve regions: refused from the request.
  pb::UpdatePayloadRequest wide;
  wide.mutable_map()->set_map_id(map_id);
  wide.mutable_payload()->set_mass_kg(1);
  for (int p = 0; p < 64; ++p) {
    pb::PointOfInterest* point = wide.add_points();
    point->set_name("corner" + std::to_string(p));
    point->mutable_position_m()->set_z(0.001 * p);
  }
  for (const char* r :
       {"skull_forehead", "face", "neck", "back_shoulders", "chest", "abdomen", "pelvis",
        "upper_arm_elbow", "lower_arm_wrist", "hand_fingers", "thigh_knee", "lower_leg"}) {
    wide.add_regions(r);
  }
  wide.set_velocities(true);
  pb::UpdatePayloadResponse payload_reply;
  auto c3 = context(60);
  const auto start = Clock::now();
  const grpc::Status refused = stub->UpdatePayload(c3.get(), wide, &payload_reply);
  expect_code(refused, grpc::StatusCode::RESOURCE_EXHAUSTED,
              "more than the limit 16777216 (--max-message-bytes)");
  EXPECT_THAT(refused.error_message(),
              HasSubstr("6 directions x 65 points x 12 regions take up to"));
  // One direction without regions fits the reply limit but not the caller's memory (its scratch).
  wide.clear_regions();
  wide.add_directions(0);
  auto c4 = context(60);
  expect_code(stub->UpdatePayload(c4.get(), wide, &payload_reply),
              grpc::StatusCode::RESOURCE_EXHAUSTED, "--max-caller-memory");
  // QueryPoint: many configurations x points x regions.
  pb::QueryPointRequest query;
  query.set_robot("puma560");
  query.mutable_direction()->set_x(1);
  for (int k = 0; k < 1000; ++k) {
    auto* q = query.add_configurations();
    for (int j = 0; j < 6; ++j) q->add_joint_positions_rad(0.1 * j);
  }
  for (int p = 0; p < 64; ++p) query.add_points()->set_name("p" + std::to_string(p));
  for (const char* r : {"chest", "abdomen", "pelvis", "hand_fingers"}) query.add_regions(r);
  pb::QueryPointResponse query_reply;
  auto c5 = context(60);
  expect_code(stub->QueryPoint(c5.get(), query, &query_reply), grpc::StatusCode::RESOURCE_EXHAUSTED,
              "1000 configurations x 65 points x 4 regions take up to");
  // Refused before computing: the server grew by no reply's worth.
  EXPECT_LT(proc_bytes(server.pid(), "VmHWM"), rss_before + kSlack);
  // Not a timing threshold: refusing must not wait for the (minutes of) work it would have been.
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - start).count(), 60.0);
}

// The log line of the first call of `method` with `status`: its latency_ms.
double logged_latency_ms(const std::string& log, const std::string& method,
                         const std::string& status) {
  const std::regex line("method=" + method + " [^\\n]*status=" + status + " latency_ms=([0-9.]+)");
  std::smatch m;
  if (!std::regex_search(log, m, line)) return -1;
  return std::stod(m[1]);
}

TEST(Resources, CancelledAndExpiredHeavyCallsStopPromptly) {
  TempDir dir;
  ServerProcess server(dir, dir.file("cancel.db"));
  const std::int64_t map_id = build_map(server, 100000);
  auto stub = server.stub();
  // Velocities at 64 points over 100 000 samples: tens of seconds of work on this machine.
  pb::UpdatePayloadRequest heavy = payload_with_points(map_id, 64, 0.002);
  heavy.set_velocities(true);
  // The log line of each call, once the handler has returned.
  const auto logged = [&](const std::string& status) {
    const auto until = Clock::now() + std::chrono::seconds(60);
    double ms = -1;
    while ((ms = logged_latency_ms(server.log(), "UpdatePayload", status)) < 0 &&
           Clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return ms;
  };
  // One by its deadline, then one cancelled by the client.
  auto expiring = context(1.0);
  pb::UpdatePayloadResponse ignored;
  EXPECT_EQ(stub->UpdatePayload(expiring.get(), heavy, &ignored).error_code(),
            grpc::StatusCode::DEADLINE_EXCEEDED);
  const double expired_ms = logged("DEADLINE_EXCEEDED");
  grpc::ClientContext cancelled;
  std::thread canceller([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(800));
    cancelled.TryCancel();
  });
  EXPECT_EQ(stub->UpdatePayload(&cancelled, heavy, &ignored).error_code(),
            grpc::StatusCode::CANCELLED);
  canceller.join();
  const double cancelled_ms = logged("CANCELLED");
  // The server's own figure of each call's life: the time to the stop plus the time to notice
  // it. The bound is loose for a loaded machine (the goal is half a second,
  // docs/reliability.md); the whole call would take over 20 s.
  ASSERT_GE(expired_ms, 0) << server.log();
  ASSERT_GE(cancelled_ms, 0) << server.log();
  std::cout << "server-side latency: expired after its 1 s deadline at " << expired_ms
            << " ms, cancelled at 800 ms stopped at " << cancelled_ms << " ms\n";
  EXPECT_LT(expired_ms, 1000 + 3000);
  EXPECT_LT(cancelled_ms, 800 + 3000);
  expect_peak_within(server);
}

TEST(Resources, OneCallersHeavyCallsNeitherStarveOthersNorExceedItsLimit) {
  TempDir dir;
  const std::string admin = "admin-token-0123456789abcdef",
                    greedy = "greedy-token-0123456789abcdef",
                    other = "other-token-0123456789abcdef";
  const std::string tokens = dir.file("tokens");
  {
    std::ofstream(tokens) << "admin " << admin << "\nreader " << greedy << "\nreader " << other
                          << "\n";
  }
  std::filesystem::permissions(
      tokens, std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
  ServerProcess server(
      dir, dir.file("fair.db"),
      {"--tokens-file", tokens, "--heavy-threads", "4", "--metrics-listen", "127.0.0.1:0"});
  const int metrics = metrics_port(server.log());
  auto stub = server.stub();
  pb::BuildMapRequest build_request;
  build_request.set_robot("puma560");
  *build_request.mutable_params() = small_map(100000);
  grpc::ClientContext build_context;
  build_context.AddMetadata("authorization", "Bearer " + admin);
  auto reader = stub->BuildMap(&build_context, build_request);
  pb::BuildMapResponse message;
  std::int64_t map_id = 0;
  while (reader->Read(&message)) {
    if (message.has_result()) map_id = message.result().map().map_id();
  }
  ASSERT_TRUE(reader->Finish().ok());

  pb::UpdatePayloadRequest heavy = payload_with_points(map_id, 32, 0.002);
  heavy.set_velocities(true);
  // The greedy reader sends four at once: two run, two wait their turn.
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::future<grpc::Status>> calls;
  for (int i = 0; i < 4; ++i) {
    contexts.push_back(context(120));
    contexts.back()->AddMetadata("authorization", "Bearer " + greedy);
    calls.push_back(std::async(std::launch::async, [&, i] {
      pb::UpdatePayloadResponse reply;
      return stub->UpdatePayload(contexts[static_cast<std::size_t>(i)].get(), heavy, &reply);
    }));
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  const auto until = Clock::now() + std::chrono::seconds(30);
  std::map<std::string, double> load;
  do {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    load = scrape(metrics);
  } while (value(load, "safetymap_pool_queued_calls{pool=\"heavy\"}") < 2 && Clock::now() < until);
  EXPECT_EQ(value(load, "safetymap_pool_running_calls{pool=\"heavy\"}"), 2);
  EXPECT_EQ(value(load, "safetymap_pool_queued_calls{pool=\"heavy\"}"), 2);
  // Meanwhile another reader's GetMap and QueryPoint are answered: the GetMap takes a free
  // heavy worker ahead of the greedy reader's waiting calls.
  pb::GetMapRequest get;
  get.mutable_map()->set_map_id(map_id);
  get.add_cuboids(0);
  auto c = context(20);
  c->AddMetadata("authorization", "Bearer " + other);
  pb::GetMapResponse map_reply;
  const grpc::Status got = stub->GetMap(c.get(), get, &map_reply);
  EXPECT_TRUE(got.ok()) << got.error_message();
  pb::QueryPointRequest query;
  query.set_robot("puma560");
  query.mutable_direction()->set_x(1);
  auto* q = query.add_configurations();
  for (int j = 0; j < 6; ++j) q->add_joint_positions_rad(0.2 * j);
  for (int k = 0; k < 20; ++k) {
    auto qc = context(10);
    qc->AddMetadata("authorization", "Bearer " + other);
    pb::QueryPointResponse query_reply;
    const grpc::Status answered = stub->QueryPoint(qc.get(), query, &query_reply);
    ASSERT_TRUE(answered.ok()) << answered.error_message();
  }
  const auto still = scrape(metrics);
  EXPECT_EQ(value(still, "safetymap_pool_running_calls{pool=\"heavy\"}"), 2);
  for (auto& ctx : contexts) ctx->TryCancel();
  for (auto& call : calls) EXPECT_EQ(call.get().error_code(), grpc::StatusCode::CANCELLED);
  expect_peak_within(server);
}

TEST(Resources, RepliesThatClientsNeverReadAreBoundedAndCancelled) {
  TempDir dir;
  ServerProcess server(
      dir, dir.file("unread.db"),
      with(kSmallBudget, {"--stalled-reply-seconds", "3", "--metrics-listen", "127.0.0.1:0"}));
  const int metrics = metrics_port(server.log());
  const std::int64_t map_id = build_map(server, 20000);  // each series reply: about 2 MB
  const std::size_t rss_before = proc_bytes(server.pid(), "VmRSS");
  // 20 connections x 50 GetMap calls that nobody reads: 2 GB of replies if they were all kept.
  const std::string out = dir.file("unread.out");
  const std::string command = "PYTHONPATH=" + std::string(SAFETYMAP_PYTHON_STUBS_DIR) +
                              " /usr/bin/python3 " + SAFETYMAP_SOURCE_DIR +
                              "/tests/server/unread_replies.py " + std::to_string(server.port()) +
                              " " + std::to_string(map_id) + " 20 50 >" + out;
  FILE* attacker = popen(command.c_str(), "w");
  ASSERT_NE(attacker, nullptr);
  const auto until = Clock::now() + std::chrono::seconds(60);
  while (read_text(out).find("sent") == std::string::npos && Clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_THAT(read_text(out), HasSubstr("sent"));
  // The calls are answered; their replies wait for a client that does not read.
  std::map<std::string, double> during;
  const auto answered = Clock::now() + std::chrono::seconds(60);
  do {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    during = scrape(metrics);
  } while (value(during, "safetymap_unsent_replies") == 0 && Clock::now() < answered);
  EXPECT_GT(value(during, "safetymap_unsent_replies"), 0);
  EXPECT_LE(value(during, "safetymap_memory_reserved_bytes"),
            value(during, "safetymap_memory_budget_bytes"));
  EXPECT_LT(proc_bytes(server.pid(), "VmRSS"), rss_before + 256 * kMiB + kOverhead);
  // Other clients are still served meanwhile: small calls have their share of the budget.
  auto stub = server.stub();
  pb::GetMapRequest small;
  small.mutable_map()->set_map_id(map_id);
  small.add_cuboids(0);
  pb::GetMapResponse reply;
  auto c = context(10);
  const grpc::Status status = stub->GetMap(c.get(), small, &reply);
  EXPECT_TRUE(status.ok()) << status.error_message();
  // After --stalled-reply-seconds the unread replies are cancelled and their memory is free,
  // while the attacker still holds its connections open.
  const auto settle = Clock::now() + std::chrono::seconds(30);
  std::map<std::string, double> after;
  do {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    after = scrape(metrics);
  } while ((value(after, "safetymap_unsent_replies") > 0 ||
            value(after, "safetymap_memory_reserved_bytes") > 0) &&
           Clock::now() < settle);
  EXPECT_EQ(value(after, "safetymap_unsent_replies"), 0);
  EXPECT_EQ(value(after, "safetymap_memory_reserved_bytes"), 0);
  EXPECT_THAT(server.log(), HasSubstr("stalled_replies_cancelled"));
  EXPECT_LT(proc_bytes(server.pid(), "VmHWM"), rss_before + 256 * kMiB + kOverhead);
  pclose(attacker);
}

TEST(Resources, MemoryGoesBackAfterLargeCalls) {
  TempDir dir;
  ServerProcess server(dir, dir.file("retain.db"));
  const std::int64_t map_id = build_map(server, 100000);
  auto stub = server.stub();
  pb::UpdatePayloadRequest large = payload_with_points(map_id, 16, 0.01);
  large.add_directions(0);
  large.set_series_limit(2'000'000);  // 1.7 M figures: about 30 MB of reply, more of scratch
  std::vector<std::size_t> after;
  for (int i = 0; i < 3; ++i) {
    auto c = context(120);
    pb::UpdatePayloadResponse reply;
    const grpc::Status status = stub->UpdatePayload(c.get(), large, &reply);
    ASSERT_TRUE(status.ok()) << status.error_message();
    EXPECT_GT(reply.ByteSizeLong(), 25 * kMiB);
    std::this_thread::sleep_for(std::chrono::milliseconds(300));  // OnDone frees the reply
    after.push_back(proc_bytes(server.pid(), "VmRSS"));
  }
  expect_peak_within(server);
  // Three identical calls: what the first left behind is not added to by the others.
  EXPECT_LT(after[2], after[0] + kSlack) << after[0] / kMiB << " -> " << after[2] / kMiB << " MiB";
}

TEST(Resources, BadResourceFlagsAreRefusedAtStart) {
  TempDir dir;
  {
    ServerProcess server(dir, dir.file("flags.db"), {"--max-memory", std::to_string(512 * kMiB)},
                         WaitFor::kNothing);
    EXPECT_EQ(server.wait(30), 2);
    EXPECT_THAT(server.log(),
                HasSubstr("max-memory: 536870912 must exceed map-cache-bytes (1073741824)"));
  }
  {
    ServerProcess server(dir, dir.file("flags.db"), {"--max-request-bytes", "100000"},
                         WaitFor::kNothing);
    EXPECT_EQ(server.wait(30), 2);
    EXPECT_THAT(server.log(),
                HasSubstr("max-request-bytes: 100000 must be at least max-urdf-bytes"));
  }
}

}  // namespace
}  // namespace safetymap::testing
