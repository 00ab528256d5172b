// StreamSpeedLimit through the real safetymapd: every reply equals engine::speed_limit_at for the
// same state, bit for bit; a new setup mid-stream; errors that name the message and the field;
// a stream's end by client cancellation, deadline, a client that stops reading, idleness and
// SIGTERM; the caps on open streams, and thousands of idle streams that lock no one out.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <numbers>
#include <regex>
#include <thread>

#include <gmock/gmock.h>
#include <google/protobuf/util/message_differencer.h>

#include "engine/trajectory.hpp"
#include "proc_memory.hpp"
#include "rpc/convert.hpp"
#include "rpc/convert_trajectory.hpp"
#include "server_harness.hpp"
#include "tests/support/sanitized_build.hpp"
#include "tests/support/shipped_robots.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;
using Stream = grpc::ClientReaderWriter<pb::SpeedLimitRequest, pb::SpeedLimitResponse>;

// A PUMA 560 setup: the paper's payload, its point of interest as a checked point, two regions.
pb::SpeedLimitSetup puma_setup(double payload_mass_kg) {
  Payload payload = paper_payload("tool");
  payload.mass_kg = payload_mass_kg;
  const PointOfInterest tool = payload.points.front();
  payload.points.clear();
  engine::TrajectoryRequest setup;
  setup.payload = payload;
  setup.points.push_back({tool, {}});
  setup.iso.regions = {"chest", "hand_fingers"};
  pb::SpeedLimitSetup out;
  rpc::to_proto(setup, &out);
  out.set_robot("puma560");
  return out;
}

struct State {
  VecX q, qd;
};

// Smooth states within the PUMA 560's joint limits; some faster than its velocity limits, and
// one standing still.
std::vector<State> puma_states(int count) {
  const Model& model = shipped_model("puma560");
  const VecX lower = model.lower_limits(), upper = model.upper_limits(),
             qd_max = model.velocity_limits();
  std::vector<State> out;
  for (int k = 0; k < count; ++k) {
    State s{VecX(model.dof()), VecX(model.dof())};
    for (int i = 0; i < model.dof(); ++i) {
      const double angle = 0.37 * k + 2 * std::numbers::pi * i / model.dof();
      s.q[i] = 0.5 * (lower[i] + upper[i]) + 0.3 * 0.5 * (upper[i] - lower[i]) * std::sin(angle);
      s.qd[i] = k == 3 ? 0.0 : 1.2 * qd_max[i] * std::cos(angle);
    }
    out.push_back(std::move(s));
  }
  return out;
}

pb::SpeedLimitRequest state_message(const State& s, std::uint64_t sequence) {
  pb::SpeedLimitRequest m;
  m.set_sequence(sequence);
  m.mutable_joint_positions_rad()->Add(s.q.data(), s.q.data() + s.q.size());
  m.mutable_joint_velocities_radps()->Add(s.qd.data(), s.qd.data() + s.qd.size());
  return m;
}

// The engine's answer to `setup` at `state`, as the reply would carry it (the first reply after
// a setup also lists the points and the plan's notes).
struct Expected {
  pb::SpeedLimitResponse reply;
  engine::StateSpeedLimit state;
  std::vector<std::string> notes;
};

class Engine {
 public:
  explicit Engine(const pb::SpeedLimitSetup& setup)
      : model_(shipped_model("puma560")),
        setup_(rpc::from_proto(setup)),
        plan_(engine::plan_speed_limit(model_, setup_)),
        ws_(model_) {}

  Expected at(const State& s, std::uint64_t sequence, bool first) {
    Expected e;
    engine::speed_limit_at(model_, ws_, setup_, plan_, s.q, s.qd, e.state);
    if (first) rpc::describe(plan_, &e.reply);
    rpc::to_proto(e.state, plan_, &e.reply);
    e.reply.set_sequence(sequence);
    e.notes = plan_.notes;
    return e;
  }

 private:
  const Model& model_;
  engine::TrajectoryRequest setup_;
  engine::SpeedLimitPlan plan_;
  Workspace ws_;
};

// `got` equals the engine's reply bit for bit (doubles compared exactly), the payload's warnings
// aside (the server adds them to the plan's notes).
void expect_equal(const pb::SpeedLimitResponse& got, const Expected& want) {
  EXPECT_EQ(got.sequence(), want.reply.sequence());
  EXPECT_EQ(got.scaling(), want.state.scaling);
  EXPECT_EQ(got.max_ratio(), want.state.max_ratio);
  EXPECT_EQ(got.joint_scaling(), want.state.joint_scaling);
  EXPECT_EQ(got.has_limiting(), want.state.limiting.has_value());
  for (const std::string& note : want.reply.warnings())
    EXPECT_THAT(got.warnings(), ::testing::Contains(note));
  pb::SpeedLimitResponse a = got, b = want.reply;
  a.clear_warnings();
  b.clear_warnings();
  std::string differences;
  google::protobuf::util::MessageDifferencer differencer;
  differencer.ReportDifferencesToString(&differences);
  EXPECT_TRUE(differencer.Compare(a, b)) << differences;
}

// Sends puma_states(count), the first with puma_setup(2), reading the reply to each.
void exchange_states(Stream& stream, int count) {
  const std::vector<State> states = puma_states(count);
  for (std::size_t k = 0; k < states.size(); ++k) {
    pb::SpeedLimitRequest message = state_message(states[k], k);
    if (k == 0) *message.mutable_setup() = puma_setup(2);
    ASSERT_TRUE(stream.Write(message));
    pb::SpeedLimitResponse reply;
    ASSERT_TRUE(stream.Read(&reply));
  }
}

std::unique_ptr<grpc::ClientContext> stream_context(const std::string& request_id,
                                                    double seconds = 30) {
  auto c = context(seconds);
  c->AddMetadata("x-request-id", request_id);
  return c;
}

// The server's call log line for `request_id`, waited for (a stream's line comes at its end).
std::string call_line(const ServerProcess& server, const std::string& request_id) {
  const std::regex line("[^\\n]*method=StreamSpeedLimit[^\\n]*request_id=" + request_id + "\\b");
  const auto until = Clock::now() + std::chrono::seconds(20);
  while (Clock::now() < until) {
    const std::string log = server.log();
    std::smatch m;
    if (std::regex_search(log, m, line)) return m.str();
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ADD_FAILURE() << "no log line for " << request_id << "; log:\n" << server.log();
  return "";
}

// The server still answers: health SERVING and a fresh stream's first reply.
void expect_responsive(const ServerProcess& server) {
  EXPECT_EQ(server.health_status(), health::HealthCheckResponse::SERVING);
  auto stub = server.stub();
  auto c = context(10);
  auto stream = stub->StreamSpeedLimit(c.get());
  ASSERT_NO_FATAL_FAILURE(exchange_states(*stream, 2));
  stream->WritesDone();
  const grpc::Status status = stream->Finish();
  EXPECT_TRUE(status.ok()) << status.error_message();
}

class SpeedLimitStream : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    server_ = new ServerProcess(*dir_, dir_->file("stream.db"),
                                {"--stalled-reply-seconds", "1", "--stream-idle-seconds", "1"});
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }
  static TempDir* dir_;
  static ServerProcess* server_;
};
TempDir* SpeedLimitStream::dir_ = nullptr;
ServerProcess* SpeedLimitStream::server_ = nullptr;

TEST_F(SpeedLimitStream, EveryReplyEqualsTheEngine) {
  const pb::SpeedLimitSetup setup = puma_setup(2);
  Engine engine(setup);
  const std::vector<State> states = puma_states(40);
  auto stub = server_->stub();
  auto c = stream_context("stream-equal");
  auto stream = stub->StreamSpeedLimit(c.get());
  int limited = 0, still = 0;
  for (std::size_t k = 0; k < states.size(); ++k) {
    SCOPED_TRACE("message " + std::to_string(k));
    const std::uint64_t sequence = 1000 + 7 * k;  // echoed, whatever it is
    pb::SpeedLimitRequest message = state_message(states[k], sequence);
    if (k == 0) *message.mutable_setup() = setup;
    ASSERT_TRUE(stream->Write(message));
    pb::SpeedLimitResponse reply;
    ASSERT_TRUE(stream->Read(&reply));
    const Expected want = engine.at(states[k], sequence, k == 0);
    expect_equal(reply, want);
    if (k == 0) {
      // The first reply lists the points (tip, tool) and the plan's notes.
      ASSERT_GE(reply.points_size(), 2);
      EXPECT_EQ(reply.points(0).name(), "tip");
      EXPECT_EQ(reply.points(1).name(), "tool");
      EXPECT_FALSE(want.notes.empty());
    } else {
      EXPECT_EQ(reply.points_size(), 0);
      EXPECT_EQ(reply.warnings_size(), 0);
    }
    limited += reply.scaling() < 1;
    still += !reply.has_limiting();
  }
  EXPECT_GT(limited, 0);  // the states do reach the limit
  EXPECT_EQ(still, 1);    // the state standing still has no limiting point
  ASSERT_TRUE(stream->WritesDone());
  const grpc::Status status = stream->Finish();
  EXPECT_TRUE(status.ok()) << status.error_message();
  EXPECT_THAT(call_line(*server_, "stream-equal"), HasSubstr("status=OK"));
}

TEST_F(SpeedLimitStream, NewSetupMidStreamAppliesToTheRepliesAfterIt) {
  const pb::SpeedLimitSetup light = puma_setup(2), heavy = puma_setup(8);
  Engine light_engine(light), heavy_engine(heavy);
  const std::vector<State> states = puma_states(12);
  auto stub = server_->stub();
  auto c = stream_context("stream-setup");
  auto stream = stub->StreamSpeedLimit(c.get());
  std::vector<pb::SpeedLimitResponse> before;
  int differ = 0;
  for (int pass = 0; pass < 2; ++pass) {
    for (std::size_t k = 0; k < states.size(); ++k) {
      SCOPED_TRACE("pass " + std::to_string(pass) + ", state " + std::to_string(k));
      const std::uint64_t sequence = pass * states.size() + k;
      pb::SpeedLimitRequest message = state_message(states[k], sequence);
      if (k == 0) *message.mutable_setup() = pass == 0 ? light : heavy;
      ASSERT_TRUE(stream->Write(message));
      pb::SpeedLimitResponse reply;
      ASSERT_TRUE(stream->Read(&reply));
      Engine& engine = pass == 0 ? light_engine : heavy_engine;
      expect_equal(reply, engine.at(states[k], sequence, k == 0));
      if (pass == 0) {
        before.push_back(reply);
      } else {
        differ += reply.max_ratio() != before[k].max_ratio();
      }
    }
  }
  // The heavier payload changes the ratio wherever a point moves (all states but one).
  EXPECT_EQ(differ, static_cast<int>(states.size()) - 1);
  ASSERT_TRUE(stream->WritesDone());
  EXPECT_TRUE(stream->Finish().ok());
}

TEST_F(SpeedLimitStream, ClientCancellationMidStream) {
  auto stub = server_->stub();
  auto c = stream_context("stream-cancel");
  auto stream = stub->StreamSpeedLimit(c.get());
  ASSERT_NO_FATAL_FAILURE(exchange_states(*stream, 5));
  c->TryCancel();
  pb::SpeedLimitResponse reply;
  EXPECT_FALSE(stream->Read(&reply));
  EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::CANCELLED);
  EXPECT_THAT(call_line(*server_, "stream-cancel"), HasSubstr("status=CANCELLED"));
  expect_responsive(*server_);
}

TEST_F(SpeedLimitStream, DeadlineEndsTheStream) {
  auto stub = server_->stub();
  auto c = stream_context("stream-deadline", 1.0);
  auto stream = stub->StreamSpeedLimit(c.get());
  ASSERT_NO_FATAL_FAILURE(exchange_states(*stream, 1));
  // Nothing more is sent: the next read ends at the deadline.
  pb::SpeedLimitResponse reply;
  EXPECT_FALSE(stream->Read(&reply));
  EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_THAT(call_line(*server_, "stream-deadline"), HasSubstr("status=DEADLINE_EXCEEDED"));
  expect_responsive(*server_);
}

// A client that keeps writing and never reads: the server's write waits, its reply counts as
// unsent and is cancelled after --stalled-reply-seconds (1 s here); the stream ends and the
// server goes on answering others.
TEST_F(SpeedLimitStream, ClientThatStopsReadingIsCancelled) {
  const std::vector<State> states = puma_states(16);
  // gRPC's transport reads ahead of the application (64 KiB per stream, more as its bandwidth
  // probe grows the window): keep that small, so that unread replies stop the server's writes.
  grpc::ChannelArguments arguments;
  arguments.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  arguments.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 1024);
  auto stub = pb::SafetyMap::NewStub(
      grpc::CreateCustomChannel(server_->address(), grpc::InsecureChannelCredentials(), arguments));
  auto c = stream_context("stream-unread", 60);
  auto stream = stub->StreamSpeedLimit(c.get());
  // Writes block once the flow control windows are full, and fail once the server has
  // cancelled the stream. Bounded: 200 000 small messages are far more than the windows hold.
  int written = 0;
  for (; written < 200000; ++written) {
    pb::SpeedLimitRequest message =
        state_message(states[static_cast<std::size_t>(written) % states.size()], written);
    if (written == 0) *message.mutable_setup() = puma_setup(2);
    if (!stream->Write(message)) break;
  }
  EXPECT_LT(written, 200000) << "the server took every message without its replies being read";
  EXPECT_THAT(call_line(*server_, "stream-unread"), HasSubstr("status=CANCELLED"));
  EXPECT_THAT(server_->log(), HasSubstr("stalled_replies_cancelled calls=1"));
  expect_responsive(*server_);
  c->TryCancel();  // the client's side: its unread replies are dropped
  stream->Finish();
}

TEST_F(SpeedLimitStream, FirstMessageWithoutSetupIsRefused) {
  auto stub = server_->stub();
  auto c = context(10);
  auto stream = stub->StreamSpeedLimit(c.get());
  ASSERT_TRUE(stream->Write(state_message(puma_states(1)[0], 0)));
  pb::SpeedLimitResponse reply;
  EXPECT_FALSE(stream->Read(&reply));
  const grpc::Status status = stream->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("message 0: setup: required in the first message"));
}

TEST_F(SpeedLimitStream, BadStateMidStreamNamesTheMessageAndTheField) {
  struct Case {
    std::function<void(pb::SpeedLimitRequest&)> spoil;
    std::string message;
  };
  const std::vector<Case> cases = {
      {[](pb::SpeedLimitRequest& m) { m.mutable_joint_positions_rad()->RemoveLast(); },
       "message 3: joint_positions_rad"},
      {[](pb::SpeedLimitRequest& m) { m.set_joint_velocities_radps(2, std::nan("")); },
       "message 3: joint_velocities_radps"},
      {[](pb::SpeedLimitRequest& m) { m.set_joint_positions_rad(1, 10.0); },
       "message 3: joint_positions_rad"},
  };
  const std::vector<State> states = puma_states(4);
  auto stub = server_->stub();
  for (const Case& bad : cases) {
    SCOPED_TRACE(bad.message);
    auto c = context(10);
    auto stream = stub->StreamSpeedLimit(c.get());
    for (std::size_t k = 0; k < states.size(); ++k) {
      pb::SpeedLimitRequest message = state_message(states[k], k);
      if (k == 0) *message.mutable_setup() = puma_setup(2);
      if (k == 3) bad.spoil(message);
      ASSERT_TRUE(stream->Write(message));
      pb::SpeedLimitResponse reply;
      EXPECT_EQ(stream->Read(&reply), k < 3);
    }
    const grpc::Status status = stream->Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(status.error_message(), HasSubstr(bad.message));
  }
  // A bad setup mid-stream names its message too.
  auto c = context(10);
  auto stream = stub->StreamSpeedLimit(c.get());
  pb::SpeedLimitRequest message = state_message(states[0], 0);
  *message.mutable_setup() = puma_setup(2);
  ASSERT_TRUE(stream->Write(message));
  pb::SpeedLimitResponse reply;
  ASSERT_TRUE(stream->Read(&reply));
  message = state_message(states[1], 1);
  *message.mutable_setup() = puma_setup(2);
  message.mutable_setup()->set_regions(0, "elbow");
  ASSERT_TRUE(stream->Write(message));
  EXPECT_FALSE(stream->Read(&reply));
  const grpc::Status status = stream->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("message 1: "));
  EXPECT_THAT(status.error_message(), HasSubstr("elbow"));
}

// A stream that sends no first message is ended after --stream-idle-seconds (1 s here), with a
// status that says why; a stream that has sent one may then pause for longer.
TEST_F(SpeedLimitStream, StreamWithoutAFirstMessageIsEndedAfterTheIdleTime) {
  auto stub = server_->stub();
  auto idle = stream_context("stream-idle", 30);
  auto silent = stub->StreamSpeedLimit(idle.get());
  auto c = stream_context("stream-paused", 30);
  auto paused = stub->StreamSpeedLimit(c.get());
  ASSERT_NO_FATAL_FAILURE(exchange_states(*paused, 1));
  pb::SpeedLimitResponse reply;
  EXPECT_FALSE(silent->Read(&reply));
  const grpc::Status status = silent->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << status.error_message();
  EXPECT_THAT(status.error_message(),
              HasSubstr("StreamSpeedLimit: no first message within 1 s of the stream's start "
                        "(--stream-idle-seconds)"));
  EXPECT_THAT(call_line(*server_, "stream-idle"), HasSubstr("status=DEADLINE_EXCEEDED"));
  EXPECT_THAT(server_->log(), HasSubstr("idle_streams_ended streams="));
  // The stream with a first message was idle as long, and goes on.
  ASSERT_NO_FATAL_FAILURE(exchange_states(*paused, 2));
  paused->WritesDone();
  const grpc::Status finished = paused->Finish();
  EXPECT_TRUE(finished.ok()) << finished.error_message();
}

// A channel of its own: a connection that no other channel of the test shares.
std::unique_ptr<pb::SafetyMap::Stub> own_connection(const ServerProcess& server) {
  grpc::ChannelArguments arguments;
  arguments.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  return pb::SafetyMap::NewStub(
      grpc::CreateCustomChannel(server.address(), grpc::InsecureChannelCredentials(), arguments));
}

// An open stream that has had its first reply.
struct OpenStream {
  std::unique_ptr<grpc::ClientContext> context;
  std::unique_ptr<Stream> stream;
};

OpenStream open_stream(pb::SafetyMap::Stub& stub, const std::string& token,
                       const std::string& request_id = "-") {
  OpenStream s{stream_context(request_id, 60), nullptr};
  s.context->AddMetadata("authorization", "Bearer " + token);
  s.stream = stub.StreamSpeedLimit(s.context.get());
  exchange_states(*s.stream, 1);
  return s;
}

// A stream the server refuses at its start: its status.
grpc::Status refused_stream(pb::SafetyMap::Stub& stub, const std::string& token) {
  auto c = context(30);
  c->AddMetadata("authorization", "Bearer " + token);
  auto stream = stub.StreamSpeedLimit(c.get());
  pb::SpeedLimitResponse reply;
  EXPECT_FALSE(stream->Read(&reply));
  return stream->Finish();
}

void close_stream(OpenStream& s) {
  s.stream->WritesDone();
  const grpc::Status status = s.stream->Finish();
  EXPECT_TRUE(status.ok()) << status.error_message();
}

// The caps on open streams: --max-speed-limit-streams-per-connection (4 here) on one connection,
// --max-speed-limit-streams-per-caller (6 here) over all of a caller's connections; another
// caller's streams are not counted against either, and a closed stream frees its place.
TEST(SpeedLimitStreamCaps, PerCallerAndPerConnectionCapsRefuseNamingTheFlag) {
  TempDir dir;
  const std::string greedy = "greedy-token-0123456789abcdef",
                    other = "other-token-0123456789abcdef";
  const std::string tokens = dir.file("tokens");
  { std::ofstream(tokens) << "reader " << greedy << "\nreader " << other << "\n"; }
  std::filesystem::permissions(
      tokens, std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
  ServerProcess server(dir, dir.file("caps.db"),
                       {"--tokens-file", tokens, "--max-speed-limit-streams-per-connection", "4",
                        "--max-speed-limit-streams-per-caller", "6"});
  auto a = own_connection(server), b = own_connection(server);
  std::vector<OpenStream> open;
  for (int k = 0; k < 4; ++k) {
    open.push_back(open_stream(*a, greedy, "capped-" + std::to_string(k)));
    ASSERT_FALSE(::testing::Test::HasFatalFailure());
  }
  grpc::Status status = refused_stream(*a, greedy);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << status.error_message();
  EXPECT_THAT(status.error_message(),
              HasSubstr("StreamSpeedLimit: this connection has 4 streams open already "
                        "(--max-speed-limit-streams-per-connection)"));
  for (int k = 0; k < 2; ++k) {
    open.push_back(open_stream(*b, greedy));
    ASSERT_FALSE(::testing::Test::HasFatalFailure());
  }
  status = refused_stream(*b, greedy);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << status.error_message();
  EXPECT_THAT(status.error_message(),
              HasSubstr("StreamSpeedLimit: this caller has 6 streams open already "
                        "(--max-speed-limit-streams-per-caller)"));
  // Another caller on the same connection is not held to the greedy caller's cap.
  OpenStream others = open_stream(*b, other);
  ASSERT_FALSE(::testing::Test::HasFatalFailure());
  close_stream(others);
  // A closed stream gives its place back (once the server is done with it: its log line).
  close_stream(open.front());
  open.erase(open.begin());
  EXPECT_THAT(call_line(server, "capped-0"), HasSubstr("status=OK"));
  open.push_back(open_stream(*b, greedy));
  ASSERT_FALSE(::testing::Test::HasFatalFailure());
  for (OpenStream& s : open) close_stream(s);
}

// 2000 streams that never send a message, over 40 connections (50 each; gRPC allows 64 calls per
// connection): each connection keeps 32 (--max-speed-limit-streams-per-connection) and the
// rest are refused; those held reserve no memory, so another client's QueryPoint, GetMap and new
// stream are answered while they stay open, on a small budget that 2000 streams of 256 KiB each
// would fill twice over. tests/server/idle_streams.py is the attacker.
TEST(SpeedLimitStreamCaps, ThousandsOfIdleStreamsLockNoOtherCallerOut) {
  TempDir dir;
  ServerProcess server(
      dir, dir.file("idle.db"),
      {"--max-memory", std::to_string(512 << 20), "--map-cache-bytes", std::to_string(256 << 20),
       "--max-caller-memory", std::to_string(32 << 20), "--stream-idle-seconds", "120"});
  auto stub = server.stub();
  const BuildRun run = build(*stub, "puma560", small_map(5000, 1), 600);
  ASSERT_TRUE(run.status.ok()) << run.status.error_message();
  const std::size_t rss_before = proc_bytes(server.pid(), "VmRSS");
  const std::string out = dir.file("idle.out");
  const std::string command = "/usr/bin/python3 " + std::string(SAFETYMAP_SOURCE_DIR) +
                              "/tests/server/idle_streams.py " + std::to_string(server.port()) +
                              " 40 50 >" + out;
  FILE* attacker = popen(command.c_str(), "w");
  ASSERT_NE(attacker, nullptr);
  const auto until = Clock::now() + std::chrono::seconds(60);
  while (read_text(out).find("sent") == std::string::npos && Clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_THAT(read_text(out), HasSubstr("sent"));
  // The server has taken them all in once it has refused the 720 over the caps (their log lines).
  const std::regex refused_line("method=StreamSpeedLimit [^\n]*status=RESOURCE_EXHAUSTED");
  const auto refused = [&] {
    const std::string log = server.log();
    return std::distance(std::sregex_iterator(log.begin(), log.end(), refused_line),
                         std::sregex_iterator());
  };
  const auto taken = Clock::now() + std::chrono::seconds(60);
  while (refused() < 720 && Clock::now() < taken) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_EQ(refused(), 720);
  // Another client, each call three times.
  for (int k = 0; k < 3; ++k) {
    pb::QueryPointRequest query;
    query.set_robot("puma560");
    query.mutable_direction()->set_x(1);
    auto* q = query.add_configurations();
    for (int j = 0; j < 6; ++j) q->add_joint_positions_rad(0.2 * j);
    pb::QueryPointResponse query_reply;
    auto qc = context(10);
    const grpc::Status answered = stub->QueryPoint(qc.get(), query, &query_reply);
    EXPECT_TRUE(answered.ok()) << answered.error_message();
    pb::GetMapRequest get;
    get.mutable_map()->set_map_id(run.result.map().map_id());
    get.add_cuboids(0);
    pb::GetMapResponse map_reply;
    auto gc = context(10);
    const grpc::Status got = stub->GetMap(gc.get(), get, &map_reply);
    EXPECT_TRUE(got.ok()) << got.error_message();
    auto sc = context(10);
    auto stream = stub->StreamSpeedLimit(sc.get());
    ASSERT_NO_FATAL_FAILURE(exchange_states(*stream, 2));
    stream->WritesDone();
    const grpc::Status streamed = stream->Finish();
    EXPECT_TRUE(streamed.ok()) << streamed.error_message();
  }
  const std::size_t peak = proc_bytes(server.pid(), "VmHWM");
  pclose(attacker);  // closes its standard input: it reports and closes its connections
  const std::string report = read_text(out);
  std::cout << report << "RSS before " << rss_before / (1 << 20) << " MiB, peak "
            << peak / (1 << 20) << " MiB\n";
  EXPECT_THAT(report, HasSubstr("ended 8 720 StreamSpeedLimit: this connection has 32 streams "
                                "open already (--max-speed-limit-streams-per-connection)"));
  EXPECT_THAT(report, HasSubstr("open 1280"));
  EXPECT_LT(peak, rss_before + (kAddressSanitizedBuild ? 512 : 64) * (std::size_t{1} << 20));
}

// SIGTERM with a stream open: the stream is cancelled at once (the client sees CANCELLED, or
// UNAVAILABLE; the server logs UNAVAILABLE, shutting down) and the daemon exits long before its
// grace period ends.
TEST(SpeedLimitStreamShutdown, SigtermEndsAnOpenStreamAndTheDaemonExits) {
  TempDir dir;
  ServerProcess server(dir, dir.file("shutdown.db"), {"--shutdown-grace", "60"});
  auto stub = server.stub();
  auto c = stream_context("stream-sigterm", 120);
  auto stream = stub->StreamSpeedLimit(c.get());
  ASSERT_NO_FATAL_FAILURE(exchange_states(*stream, 3));
  server.signal(SIGTERM);
  pb::SpeedLimitResponse reply;
  EXPECT_FALSE(stream->Read(&reply));
  const grpc::Status status = stream->Finish();
  EXPECT_THAT(status.error_code(),
              ::testing::AnyOf(grpc::StatusCode::UNAVAILABLE, grpc::StatusCode::CANCELLED))
      << status.error_message();
  // Bounded by half the grace period: the open stream does not hold the daemon.
  EXPECT_EQ(server.wait(30.0), 0) << server.log();
  const std::string log = server.log();
  EXPECT_THAT(log, HasSubstr("streams_cancelled=1"));
  EXPECT_THAT(call_line(server, "stream-sigterm"), HasSubstr("status=UNAVAILABLE"));
  EXPECT_THAT(log, HasSubstr("stopped shutdown_s="));
}

}  // namespace
}  // namespace safetymap::testing
