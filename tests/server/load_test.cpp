// safetymap-load: its histogram against exact percentiles, and a short run of every workload
// (the speed-limit streams included) against the real safetymapd (bounded by call count and
// duration) that must end without an error status and with a consistent --json report.
#include <algorithm>
#include <cmath>
#include <random>
#include <regex>
#include <thread>

#include <gmock/gmock.h>

#include "core/common/json.hpp"
#include "load/cpu_usage.hpp"
#include "load/latency_histogram.hpp"
#include "server_harness.hpp"
#include "tests/support/cli_run.hpp"

namespace safetymap::testing {
namespace {

using load::LatencyHistogram;
using ::testing::HasSubstr;

const std::string kLoadBinary = std::string(SAFETYMAP_BINARY_DIR) + "/load/safetymap-load";

TEST(LatencyHistogram, BucketsCoverEveryValueOnce) {
  std::mt19937_64 random(3);
  for (int i = 0; i < 100000; ++i) {
    const std::uint64_t v = random() >> (random() % 64);
    const std::size_t b = LatencyHistogram::bucket_of(v);
    const std::uint64_t clamped =
        std::min<std::uint64_t>(v, (std::uint64_t{1} << LatencyHistogram::kMaxBits) - 1);
    ASSERT_GE(LatencyHistogram::upper_edge(b), clamped) << v;
    if (b > 0) {
      ASSERT_LT(LatencyHistogram::upper_edge(b - 1), clamped) << v;
    }
  }
  for (std::uint64_t v = 0; v < 256; ++v)
    EXPECT_EQ(LatencyHistogram::upper_edge(LatencyHistogram::bucket_of(v)), v);
}

TEST(LatencyHistogram, PercentilesWithinTheStatedResolution) {
  std::mt19937_64 random(5);
  std::lognormal_distribution<double> latency(std::log(800e3), 1.0);  // around 0.8 ms
  std::vector<std::uint64_t> values;
  LatencyHistogram h;
  for (int i = 0; i < 200000; ++i) {
    values.push_back(static_cast<std::uint64_t>(latency(random)));
    h.record(values.back());
  }
  std::sort(values.begin(), values.end());
  EXPECT_EQ(h.count(), values.size());
  EXPECT_EQ(h.max_ns(), values.back());
  for (const double q : {0.0001, 0.1, 0.5, 0.9, 0.99, 0.999, 0.9999, 1.0}) {
    const auto rank = static_cast<std::size_t>(std::ceil(q * static_cast<double>(values.size())));
    const std::uint64_t exact = values[rank - 1];
    const std::uint64_t reported = h.percentile_ns(q);
    EXPECT_GE(reported, exact) << q;
    EXPECT_LE(static_cast<double>(reported),
              static_cast<double>(exact) * (1 + LatencyHistogram::kRelativeResolution))
        << q;
  }
  double sum = 0;
  for (const std::uint64_t v : values) sum += static_cast<double>(v);
  EXPECT_NEAR(h.mean_ns(), sum / static_cast<double>(values.size()), 1e-9 * sum);
  LatencyHistogram empty;
  EXPECT_EQ(empty.percentile_ns(0.5), 0u);
}

struct LoadRun {
  int status = -1;
  std::string out, err;
};

// Runs safetymap-load with `args` (shell words), capturing stdout and stderr.
LoadRun run_load(const std::string& args) {
  static int counter = 0;
  const std::string err_path = ::testing::TempDir() + "load_stderr_" + std::to_string(getpid()) +
                               "_" + std::to_string(counter++) + ".txt";
  LoadRun run;
  FILE* pipe = popen((kLoadBinary + " " + args + " 2>" + err_path).c_str(), "r");
  char buffer[4096];
  while (std::size_t n = fread(buffer, 1, sizeof(buffer), pipe)) run.out.append(buffer, n);
  const int raw = pclose(pipe);
  run.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  run.err = read_text(err_path);
  std::filesystem::remove(err_path);
  return run;
}

const Json& at(const Json& object, const std::string& key) {
  static const Json missing;
  const auto it = object.find(key);
  if (it == object.end()) {
    ADD_FAILURE() << "no key '" << key << "'";
    return missing;
  }
  return *it;
}

double number(const Json& object, const std::string& key) {
  const Json& v = at(object, key);
  return v.is_number() ? v.get<double>() : NAN;
}

// Percentiles ordered and within the maximum; status counts summing to the calls.
void expect_consistent_part(const Json& part, double calls) {
  const Json& latency = at(part, "latency_ms");
  const double p50 = number(latency, "p50"), p90 = number(latency, "p90"),
               p99 = number(latency, "p99"), p999 = number(latency, "p999"),
               max = number(latency, "max");
  EXPECT_GT(p50, 0);
  EXPECT_LE(p50, p90);
  EXPECT_LE(p90, p99);
  EXPECT_LE(p99, p999);
  EXPECT_LE(p999, max);
  EXPECT_LE(number(latency, "mean"), max);
  double by_status = 0;
  for (const auto& [code, n] : at(part, "status").items()) by_status += n.get<double>();
  EXPECT_EQ(by_status, calls);
}

// The whole report: parts consistent, kinds summing to the total, no error.
Json expect_consistent_report(const LoadRun& run) {
  if (run.status != 0) {
    ADD_FAILURE() << "safetymap-load exited " << run.status << ": " << run.err;
    return parse_json("{\"kinds\":[]}", "empty");
  }
  const Json report = parse_json(run.out, "safetymap-load --json");
  const double calls = number(report, "calls");
  EXPECT_GT(calls, 0);
  EXPECT_EQ(number(report, "errors"), 0);
  EXPECT_EQ(number(at(report, "status"), "OK"), calls);
  expect_consistent_part(report, calls);
  double by_kind = 0;
  for (const Json& kind : at(report, "kinds")) {
    by_kind += number(kind, "calls");
    expect_consistent_part(kind, number(kind, "calls"));
  }
  EXPECT_EQ(by_kind, calls);
  EXPECT_NEAR(number(report, "calls_per_s"), calls / number(report, "measured_s"), 1e-9 * calls);
  EXPECT_GT(number(report, "client_cpu_s_per_call"), 0);
  EXPECT_GE(number(report, "server_cpu_s_per_call"), 0);  // NaN (null) fails
  EXPECT_EQ(number(report, "latency_resolution"), LatencyHistogram::kRelativeResolution);
  return report;
}

int metrics_port(const std::string& log) {
  std::smatch m;
  if (!std::regex_search(log, m, std::regex(R"(metrics_listening address=127\.0\.0\.1:(\d+))")))
    return 0;
  return std::stoi(m[1]);
}

const std::string kPaperQuery =
    "--robot puma560 --payload-mass 2 --payload-com 0.05,0.01,0.015 --payload-inertia "
    "0.2,0.3,0.4,0,0,0 "
    "--poi 0,0,0.1 --axis 0,0,1";

class Load : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    server_ = new ServerProcess(*dir_, dir_->file("load.db"), {"--metrics-listen", "127.0.0.1:0"});
    metrics_ = "127.0.0.1:" + std::to_string(metrics_port(server_->log()));
    const BuildRun run = build(*server_->stub(), "puma560", small_map(2000));
    map_id_ = run.result.map().map_id();
    ASSERT_TRUE(run.status.ok()) << run.status.error_message();
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }
  // A short bounded closed-loop run with the server's CPU read from its metrics.
  static LoadRun run(const std::string& args, int calls = 3000) {
    return run_load(
        "--server " + server_->address() + " --metrics " + metrics_ +
        " --json --no-progress --warmup 0.2 --duration 2 --connections 2 --in-flight 4 --calls " +
        std::to_string(calls) + " " + args);
  }
  static TempDir* dir_;
  static ServerProcess* server_;
  static std::string metrics_;
  static std::int64_t map_id_;
};
TempDir* Load::dir_ = nullptr;
ServerProcess* Load::server_ = nullptr;
std::string Load::metrics_;
std::int64_t Load::map_id_ = 0;

TEST_F(Load, EveryWorkloadRunsWithoutErrors) {
  const std::string map = " --map " + std::to_string(map_id_);
  struct Case {
    std::string kind, args;
    int calls;
  };
  const std::vector<Case> workloads = {
      {"health", "--workload health", 200000},
      {"query", "--workload query " + kPaperQuery, 200000},
      {"query", "--workload query --batch 16 " + kPaperQuery, 20000},
      {"payload",
       "--workload payload --payload-mass 2 --payload-com 0.05,0.01,0.015 "
       "--payload-inertia 0.2,0.3,0.4,0,0,0" +
           map,
       2000},
      {"map", "--workload map --region hand_fingers" + map, 20000},
  };
  for (const auto& [kind, args, calls] : workloads) {
    SCOPED_TRACE(args);
    const Json report = expect_consistent_report(run(args, calls));
    EXPECT_EQ(at(report, "workload").get<std::string>(), kind);
    EXPECT_EQ(at(report, "mode").get<std::string>(), "closed");
    ASSERT_EQ(at(report, "kinds").size(), 1u);
  }
  // The server logged the generator's request ids.
  EXPECT_THAT(server_->log(), HasSubstr("request_id=load-"));
}

TEST_F(Load, WeightedMix) {
  const Json report = expect_consistent_report(run(
      "--mix query=8,health=1,payload=1 --payload-mass 2 --map " + std::to_string(map_id_), 600));
  const auto& kinds = at(report, "kinds");
  ASSERT_EQ(kinds.size(), 3u);
  EXPECT_EQ(at(kinds[0], "kind").get<std::string>(), "query");
  EXPECT_EQ(at(kinds[1], "kind").get<std::string>(), "health");
  EXPECT_EQ(at(kinds[2], "kind").get<std::string>(), "payload");
  // The mix is a shuffled fixed sequence: its shares hold to within one sequence length.
  const double calls = number(report, "calls");
  EXPECT_NEAR(number(kinds[0], "calls"), 0.8 * calls, 100);
  EXPECT_NEAR(number(kinds[1], "calls"), 0.1 * calls, 100);
}

TEST_F(Load, WithoutWarmUpTheServerCountsExactlyTheMeasuredCalls) {
  auto scrape_ok = [&] {
    std::string error;
    const std::string text = load::fetch_metrics(metrics_, error).value_or("");
    std::smatch m;
    std::regex_search(
        text, m, std::regex(R"(safetymap_calls_total\{method="QueryPoint",code="OK"\} (\d+))"));
    return m.size() == 2 ? std::stod(m[1]) : -1.0;
  };
  const double ok_before = scrape_ok();
  const LoadRun r = run_load("--server " + server_->address() +
                             " --json --no-progress --warmup 0 --calls 500 "
                             "--connections 1 --in-flight 4 " +
                             kPaperQuery);
  const Json report = parse_json(r.out, "report");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(number(report, "calls"), 500);
  EXPECT_EQ(scrape_ok() - ok_before, 500);
  EXPECT_TRUE(at(report, "server_cpu_s_per_call").is_null());  // null: no source given
}

TEST_F(Load, OpenLoopPoissonArrivals) {
  const LoadRun r = run_load(
      "--server " + server_->address() + " --server-pid " + std::to_string(server_->pid()) +
      " --json --no-progress --warmup 0.2 --duration 1.5 --rate 400 --connections 2 "
      "--workload health");
  const Json report = expect_consistent_report(r);
  EXPECT_EQ(at(report, "mode").get<std::string>(), "open");
  EXPECT_EQ(number(report, "target_rate_per_s"), 400);
  // Arrivals in 1.5 s: Poisson with mean 600, so within 5 standard deviations.
  EXPECT_NEAR(number(report, "calls"), 600, 5 * std::sqrt(600.0));
}

TEST_F(Load, ErrorStatusesFailTheRunUnlessAllowed) {
  const std::string args =
      "--server " + server_->address() + " --no-progress --warmup 0 --calls 20 --q 1,2,3";
  LoadRun r = run_load(args);
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(
      r.err,
      HasSubstr(
          "20 of 20 calls failed (first INVALID_ARGUMENT: configurations[0]: q has 3 values"));
  EXPECT_THAT(r.out, HasSubstr("status: INVALID_ARGUMENT=20"));
  r = run_load(args + " --allow-errors --json");
  EXPECT_EQ(r.status, 0) << r.err;
  const Json report = parse_json(r.out, "report");
  EXPECT_EQ(number(at(report, "status"), "INVALID_ARGUMENT"), 20);
  EXPECT_EQ(number(report, "errors"), 20);

  r = run_load("--server " + server_->address() + " --no-progress --robot nobody --calls 5");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("GetRobot 'nobody' for its joint limits: NOT_FOUND"));
}

// --whole-arm: the speed-limit streams of a robot with link shapes (the iiwa 14's public
// collision cylinders and a capsule), every state checking every link point; a robot without
// shapes is refused, naming the flag and the robot.
TEST_F(Load, SpeedLimitStreamsOfTheWholeArm) {
  const CliRun registered = run_cli(
      "register --server " + server_->address() + " --urdf " + std::string(SAFETYMAP_SOURCE_DIR) +
      "/tests/fixtures/iiwa14_primitive_collision.urdf" +
      " --name iiwa_load --link-capsule iiwa_link_6=0.06,0,0,0,0,0.081,0"
      " --link-capsule iiwa_link_7=0.05");
  ASSERT_EQ(registered.status, 0) << registered.err;
  const std::string base = "--server " + server_->address() + " --metrics " + metrics_ +
                           " --json --no-progress --workload speed-limit --region chest "
                           "--warmup 0 --calls 200 --whole-arm --robot ";
  const Json report = expect_consistent_report(run_load(base + "iiwa_load"));
  EXPECT_EQ(number(report, "calls"), 200);
  EXPECT_TRUE(at(report, "whole_arm").get<bool>());
  EXPECT_THAT(server_->log(), HasSubstr("method=StreamSpeedLimit"));
  const LoadRun bare = run_load(base + "puma560");
  EXPECT_EQ(bare.status, 1);
  EXPECT_THAT(bare.err, HasSubstr("--whole-arm: robot 'puma560' has no link shapes; register it "
                                  "with --link-capsule"));
}

// The speed-limit workload: StreamSpeedLimit streams, at saturation over two connections and at a
// fixed rate on one; a message and its reply count as a call, a failing stream as one failed call.
TEST_F(Load, SpeedLimitStreams) {
  const std::string base = "--server " + server_->address() + " --metrics " + metrics_ +
                           " --json --no-progress --workload speed-limit --region chest "
                           "--region hand_fingers --payload-mass 2 --poi tool=0,0,0.1 ";
  Json report =
      expect_consistent_report(run_load(base + "--warmup 0.2 --duration 1 --connections 2"));
  EXPECT_EQ(at(report, "workload").get<std::string>(), "speed-limit");
  EXPECT_EQ(at(report, "mode").get<std::string>(), "stream");
  EXPECT_EQ(number(report, "streams"), 2);
  EXPECT_TRUE(at(report, "rate_hz_per_stream").is_null());  // saturation
  EXPECT_FALSE(report.contains("send_delay_ms"));
  EXPECT_FALSE(report.contains("round_trip_ms"));
  ASSERT_EQ(at(report, "kinds").size(), 1u);
  EXPECT_EQ(at(at(report, "kinds")[0], "kind").get<std::string>(), "speed-limit");

  // A message count bounds the run exactly, over both streams.
  report = expect_consistent_report(run_load(base + "--warmup 0 --calls 300 --connections 2"));
  EXPECT_EQ(number(report, "calls"), 300);

  // A fixed rate: every scheduled message of the measured second is sent (late ones too), so
  // the count is the rate times the duration, to within the one at the window's edge.
  report = expect_consistent_report(run_load(base + "--warmup 0.2 --duration 1 --rate-hz 500"));
  EXPECT_EQ(number(report, "rate_hz_per_stream"), 500);
  EXPECT_NEAR(number(report, "calls"), 500, 1);
  for (const char* part : {"send_delay_ms", "round_trip_ms"}) {
    const Json& h = at(report, part);
    EXPECT_LE(number(h, "p50"), number(h, "max")) << part;
    EXPECT_LE(number(h, "max"), number(at(report, "latency_ms"), "max")) << part;
  }
  EXPECT_THAT(server_->log(), HasSubstr("method=StreamSpeedLimit"));

  // The server refuses the setup: the stream's status is the one failed call.
  const LoadRun bad =
      run_load("--server " + server_->address() +
               " --no-progress --warmup 0 --duration 1 --workload speed-limit --region elbow");
  EXPECT_EQ(bad.status, 1);
  EXPECT_THAT(bad.err, HasSubstr("1 of 1 calls failed (first INVALID_ARGUMENT: message 0: "));
  EXPECT_THAT(bad.out, HasSubstr("status: INVALID_ARGUMENT=1"));
}

// A server that stops answering mid-stream (SIGSTOP): the stream is cancelled once a reply has
// been awaited for --deadline, and counts as one DEADLINE_EXCEEDED call.
TEST(LoadStreams, AReplyLateByTheDeadlineEndsTheStream) {
  TempDir dir;
  ServerProcess server(dir, dir.file("stopped.db"));
  LoadRun run;
  std::thread load([&] {
    run = run_load("--server " + server.address() +
                   " --no-progress --warmup 0 --duration 20 --deadline 0.5 --workload speed-limit "
                   "--region chest");
  });
  // The generator asks GetRobot for the joint limits before its stream starts.
  const auto until = Clock::now() + std::chrono::seconds(20);
  while (server.log().find("method=GetRobot") == std::string::npos && Clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // messages are flowing
  server.signal(SIGSTOP);
  load.join();
  server.signal(SIGCONT);
  EXPECT_EQ(run.status, 1);
  EXPECT_THAT(run.err, HasSubstr("calls failed (first DEADLINE_EXCEEDED: no reply within 0.500 s "
                                 "(--deadline))"));
  EXPECT_THAT(run.out, HasSubstr("DEADLINE_EXCEEDED=1"));
  EXPECT_EQ(server.health_status(), health::HealthCheckResponse::SERVING);
}

// One target naming two replicas (an ipv4: list, resolved like a dns:/// name with several
// addresses): safetymap-load and the CLI spread their calls over both, round robin.
TEST(Balancing, OneTargetReachesEveryReplica) {
  TempDir dir;
  ServerProcess a(dir, dir.file("a.db")), b(dir, dir.file("b.db"));
  const std::string target = "ipv4:" + a.address() + "," + b.address();
  const auto calls_in = [](const ServerProcess& s) {
    const std::string log = s.log();
    std::size_t n = 0;
    for (std::size_t at = log.find("method=QueryPoint"); at != std::string::npos;
         at = log.find("method=QueryPoint", at + 1)) {
      ++n;
    }
    return n;
  };
  const LoadRun r = run_load("--server " + target +
                             " --json --no-progress --warmup 0 --calls 400 --connections 1 "
                             "--in-flight 2 " +
                             kPaperQuery);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(number(parse_json(r.out, "report"), "calls"), 400);
  // Round robin over two ready replicas: each takes about half (the first calls may go to the
  // replica that connected first).
  const std::size_t on_a = calls_in(a), on_b = calls_in(b);
  EXPECT_EQ(on_a + on_b, 400u);
  EXPECT_GT(on_a, 100u);
  EXPECT_GT(on_b, 100u);

  // The CLI: a plain host:port stays on that server; the list reaches both over several runs.
  for (int i = 0; i < 6; ++i) {
    const CliRun q =
        run_cli("query --robot puma560 --q 0,0.5,-0.5,0.1,0.2,0.3 --u 1,0,0 --server " + target);
    ASSERT_EQ(q.status, 0) << q.err;
  }
  EXPECT_EQ(calls_in(a) + calls_in(b), 406u);
}

TEST(LoadFlags, UsageErrorsNameTheFlag) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"--mix query=0", "--mix: 'query=0' must be KIND=WEIGHT with an integer weight from 1"},
      {"--mix query=2,bogus=1", "--mix: 'bogus' is not one of query, payload, map, health"},
      {"--workload bogus", "--workload: 'bogus' is not one of query, payload, map, health"},
      {"--workload health --mix health=1", "give --workload or --mix, not both"},
      {"--workload payload --payload-mass 2", "the payload and map workloads need --map ID"},
      {"--workload payload --map 1", "the payload workload needs --payload-mass"},
      {"--rate 0", "--rate: '0' must be a number of calls per second > 0"},
      {"--rate 100 --in-flight 4", "--in-flight is for the closed loop"},
      {"--connections 0",
       "--connections: '0' is out of range; it must be an integer from 1 to 1000"},
      {"--duration -1", "--duration: '-1' must be a number of seconds > 0"},
      {"--method fast", "--method: 'fast' must be exact, schur, rotation_locked or point_mass"},
      {"--server localhost", "--server: 'localhost' must be HOST:PORT"},
      {"--bogus 1", "unknown flag --bogus"},
      // The payload and integer flags are those of the safetymap CLI, with its messages.
      {"--payload-com 0,0,0.1", "--payload-mass is required with a payload"},
      {"--payload-mass 2 --poi tool=0,0", "--poi: '0,0' must be 3 comma-separated numbers"},
      {"--calls 1.5",
       "--calls: '1.5' is not an integer; it must be an integer from 1 to 1125899906842624"},
      {"--contact sideways", "--contact: 'sideways' must be transient or quasi_static"},
      {"--workload speed-limit", "the speed-limit workload needs --region"},
      {"--workload speed-limit --region chest --in-flight 2",
       "--in-flight is not for the speed-limit workload"},
      {"--workload speed-limit --region chest --rate 100",
       "--rate is not for the speed-limit workload"},
      {"--mix query=1,speed-limit=1",
       "(speed-limit is a stream workload: give it with --workload)"},
      {"--rate-hz 100", "--rate-hz is for the speed-limit workload; the others use --rate"},
      {"--whole-arm", "--whole-arm is for the speed-limit workload"},
      {"--workload speed-limit --region chest --rate-hz 0",
       "--rate-hz: '0' must be a number of messages per second from above 0 to 1000000"},
  };
  for (const auto& [args, message] : cases) {
    const LoadRun r = run_load(args);
    EXPECT_EQ(r.status, 2) << args;
    EXPECT_THAT(r.err, HasSubstr(message)) << args;
  }
  const LoadRun r = run_load("--server 127.0.0.1:1 --calls 1 --no-progress --deadline 0.5");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("cannot connect to 127.0.0.1:1"));
}

}  // namespace
}  // namespace safetymap::testing
