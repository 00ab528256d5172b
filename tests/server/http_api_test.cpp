// safetymapd's HTTP endpoint (--http-listen) against the real server, through cpp-httplib's
// client: every RPC over the JSON API with the same answers as over gRPC, the error mapping and
// its messages, the body limit, tokens and roles, the loopback rule, HTTPS, and the static
// files: no path outside the root, no listing, strict security headers, content types.
#include <sys/stat.h>

#include <filesystem>
#include <set>

#include <gmock/gmock.h>
#include <google/protobuf/util/json_util.h>

#include "core/common/json.hpp"
#include "metrics_scrape.hpp"
#include "rpc/methods.hpp"
#include "rpc/status_name.hpp"
#include "server_harness.hpp"
#include "test_certificates.hpp"

// Last: it includes <resolv.h>, whose _res macro is a parameter name in Eigen's headers.
#include <httplib.h>

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

std::string to_json(const google::protobuf::Message& message) {
  std::string out;
  EXPECT_TRUE(google::protobuf::util::MessageToJsonString(message, &out).ok());
  return out;
}

template <typename Message>
Message from_json(const std::string& text) {
  Message message;
  const auto status = google::protobuf::util::JsonStringToMessage(text, &message);
  EXPECT_TRUE(status.ok()) << status.message() << "\n" << text.substr(0, 500);
  return message;
}

// The JSON API's answer equals gRPC's exactly: the same text as gRPC's message in proto3 JSON
// with every field printed (doubles print in full: shortest text that reads back the same bits,
// -0 included, which protobuf's own JSON parser would read as 0).
bool same(const std::string& json, const google::protobuf::Message& grpc_reply) {
  google::protobuf::util::JsonPrintOptions options;
  options.always_print_primitive_fields = true;
  std::string expected;
  EXPECT_TRUE(google::protobuf::util::MessageToJsonString(grpc_reply, &expected, options).ok());
  EXPECT_EQ(json, expected);
  return json == expected;
}

struct Reply {
  int status = 0;
  std::string body;
  std::string content_type;
};

Reply post(httplib::Client& client, const std::string& method, const std::string& body,
           const std::string& token = "", const std::string& type = "application/json") {
  httplib::Headers headers;
  if (!token.empty()) headers.emplace("Authorization", "Bearer " + token);
  const auto res = client.Post(("/v1/" + method).c_str(), headers, body, type.c_str());
  if (!res) {
    ADD_FAILURE() << method << ": no answer (" << httplib::to_string(res.error()) << ")";
    return {};
  }
  return {res->status, res->body, res->get_header_value("Content-Type")};
}

// The JSON error body of a reply.
Json error_of(const Reply& reply) {
  return parse_json(reply.body, "error body");
}

// The events of a Server-Sent Events body: (name, data) pairs.
std::vector<std::pair<std::string, std::string>> sse_events(const std::string& body) {
  std::vector<std::pair<std::string, std::string>> events;
  std::size_t at = 0;
  while (at < body.size()) {
    const std::size_t end = body.find("\n\n", at);
    if (end == std::string::npos) break;
    const std::string block = body.substr(at, end - at);
    at = end + 2;
    std::string name, data;
    std::istringstream lines(block);
    std::string line;
    while (std::getline(lines, line)) {
      if (line.rfind("event: ", 0) == 0) name = line.substr(7);
      if (line.rfind("data: ", 0) == 0) data = line.substr(6);
    }
    if (!name.empty()) events.emplace_back(name, data);
  }
  return events;
}

class JsonApi : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    server_ = new ServerProcess(*dir_, dir_->file("http.db"), {"--http-listen", "127.0.0.1:0"});
    port_ = http_port(server_->log());
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }
  httplib::Client client() const {
    httplib::Client c("127.0.0.1", port_);
    c.set_read_timeout(120, 0);
    return c;
  }
  static TempDir* dir_;
  static ServerProcess* server_;
  static int port_;
};
TempDir* JsonApi::dir_ = nullptr;
ServerProcess* JsonApi::server_ = nullptr;
int JsonApi::port_ = 0;

// Every method of the descriptor over JSON, each answer equal to gRPC's for the same request.
TEST_F(JsonApi, EveryMethodAnswersAsOverGrpc) {
  auto http = client();
  auto stub = server_->stub();
  std::set<std::string> called;
  const auto call = [&](const std::string& method, const google::protobuf::Message& request) {
    called.insert(method);
    const Reply reply = post(http, method, to_json(request));
    EXPECT_EQ(reply.status, 200) << method << ": " << reply.body;
    return reply;
  };

  pb::RegisterRobotRequest reg;
  reg.set_name("planar_http");
  reg.set_urdf(kPlanarUrdf);
  const auto registered = from_json<pb::RegisterRobotResponse>(call("RegisterRobot", reg).body);
  EXPECT_EQ(registered.robot().name(), "planar_http");
  EXPECT_EQ(registered.robot().dof(), 2);

  pb::ListRobotsResponse robots_grpc;
  ASSERT_TRUE(stub->ListRobots(context().get(), pb::ListRobotsRequest(), &robots_grpc).ok());
  same(call("ListRobots", pb::ListRobotsRequest()).body, robots_grpc);

  pb::GetRobotRequest get;
  get.set_robot("puma560");
  pb::GetRobotResponse robot_grpc;
  ASSERT_TRUE(stub->GetRobot(context().get(), get, &robot_grpc).ok());
  same(call("GetRobot", get).body, robot_grpc);

  // BuildMap: Server-Sent Events, progress then the result.
  pb::BuildMapRequest build_request;
  build_request.set_robot("puma560");
  *build_request.mutable_params() = small_map(20000, 5);
  const Reply built = call("BuildMap", build_request);
  EXPECT_THAT(built.content_type, HasSubstr("text/event-stream"));
  const auto events = sse_events(built.body);
  ASSERT_GE(events.size(), 2u) << built.body.substr(0, 1000);
  EXPECT_EQ(events.front().first, "progress");
  EXPECT_EQ(events.back().first, "result");
  double last_fraction = -1;
  for (std::size_t i = 0; i + 1 < events.size(); ++i) {
    ASSERT_EQ(events[i].first, "progress");
    const auto message = from_json<pb::BuildMapResponse>(events[i].second);
    ASSERT_TRUE(message.has_progress());
    EXPECT_GE(message.progress().fraction(), 0);
    EXPECT_LE(message.progress().fraction(), 1);
    last_fraction = message.progress().fraction();
  }
  EXPECT_GT(last_fraction, 0);
  const auto result = from_json<pb::BuildMapResponse>(events.back().second).result();
  const std::int64_t map_id = result.map().map_id();
  EXPECT_GT(map_id, 0);
  // The same map over gRPC comes from the store.
  const BuildRun again = build(*stub, "puma560", small_map(20000, 5));
  ASSERT_TRUE(again.status.ok());
  EXPECT_EQ(again.result.map().map_id(), map_id);

  pb::ListMapsRequest list_maps;
  pb::ListMapsResponse maps_grpc;
  ASSERT_TRUE(stub->ListMaps(context().get(), list_maps, &maps_grpc).ok());
  same(call("ListMaps", list_maps).body, maps_grpc);

  pb::ListBodyRegionsResponse regions_grpc;
  ASSERT_TRUE(
      stub->ListBodyRegions(context().get(), pb::ListBodyRegionsRequest(), &regions_grpc).ok());
  same(call("ListBodyRegions", pb::ListBodyRegionsRequest()).body, regions_grpc);

  pb::GetMapRequest get_map;
  get_map.mutable_map()->set_map_id(map_id);
  get_map.add_regions("hand_fingers");
  pb::GetMapResponse map_grpc;
  ASSERT_TRUE(stub->GetMap(context().get(), get_map, &map_grpc).ok());
  ASSERT_GT(map_grpc.cuboids_size(), 0);
  same(call("GetMap", get_map).body, map_grpc);

  pb::UpdatePayloadRequest payload;
  payload.mutable_map()->set_map_id(map_id);
  payload.mutable_payload()->set_mass_kg(2.5);
  payload.mutable_payload()->mutable_com_m()->set_z(0.05);
  payload.mutable_payload()->mutable_inertia_kgm2()->set_ixx(0.004);
  payload.mutable_payload()->mutable_inertia_kgm2()->set_iyy(0.004);
  payload.mutable_payload()->mutable_inertia_kgm2()->set_izz(0.004);
  payload.add_cuboids(map_grpc.cuboids(0).cuboid_id());
  payload.set_velocities(true);
  pb::UpdatePayloadResponse payload_grpc;
  ASSERT_TRUE(stub->UpdatePayload(context().get(), payload, &payload_grpc).ok());
  same(call("UpdatePayload", payload).body, payload_grpc);

  pb::QueryPointRequest query;
  query.set_robot("puma560");
  query.mutable_direction()->set_x(1);
  for (int c = 0; c < 3; ++c) {
    auto* q = query.add_configurations()->mutable_joint_positions_rad();
    for (int i = 0; i < 6; ++i) q->Add(0.1 * (i + 1) + 0.2 * c);
  }
  query.add_regions("hand_fingers");
  pb::QueryPointResponse query_grpc;
  ASSERT_TRUE(stub->QueryPoint(context().get(), query, &query_grpc).ok());
  same(call("QueryPoint", query).body, query_grpc);

  // ExportSamples: newline-delimited JSON, the header then the blocks, as gRPC streams them.
  pb::ExportSamplesRequest export_request;
  export_request.mutable_map()->set_map_id(map_id);
  export_request.set_samples_per_block(7000);
  const Reply exported = call("ExportSamples", export_request);
  EXPECT_THAT(exported.content_type, HasSubstr("application/x-ndjson"));
  std::vector<std::string> json_lines;
  std::istringstream text(exported.body);
  for (std::string line; std::getline(text, line);) json_lines.push_back(line);
  grpc::ClientContext export_context;
  auto reader = stub->ExportSamples(&export_context, export_request);
  std::vector<pb::ExportSamplesResponse> grpc_lines;
  for (pb::ExportSamplesResponse m; reader->Read(&m);) grpc_lines.push_back(m);
  ASSERT_TRUE(reader->Finish().ok());
  ASSERT_EQ(json_lines.size(), grpc_lines.size());
  ASSERT_EQ(json_lines.size(), 4u);  // the header and ceil(20000 / 7000) blocks
  for (std::size_t i = 0; i < json_lines.size(); ++i) same(json_lines[i], grpc_lines[i]);

  pb::CheckTrajectoryRequest trajectory;
  trajectory.set_robot("puma560");
  trajectory.add_regions("chest");
  trajectory.set_resolution(3);
  for (int k = 0; k < 3; ++k) {
    pb::TrajectoryWaypoint* w = trajectory.add_waypoints();
    w->set_t_s(0.4 * k);
    for (int i = 0; i < 6; ++i) w->add_joint_positions_rad(0.05 * (i + 1) + 0.2 * k);
  }
  pb::CheckTrajectoryResponse trajectory_grpc;
  ASSERT_TRUE(stub->CheckTrajectory(context().get(), trajectory, &trajectory_grpc).ok());
  EXPECT_TRUE(trajectory_grpc.has_retimed());
  same(call("CheckTrajectory", trajectory).body, trajectory_grpc);

  // StreamSpeedLimit: newline-delimited JSON in, one reply per line out, as the stream answers.
  std::vector<pb::SpeedLimitRequest> states(3);
  states[0].mutable_setup()->set_robot("puma560");
  states[0].mutable_setup()->add_regions("chest");
  for (std::size_t k = 0; k < states.size(); ++k) {
    states[k].set_sequence(10 + k);
    for (int i = 0; i < 6; ++i) {
      states[k].add_joint_positions_rad(0.1 * (i + 1) + 0.2 * static_cast<double>(k));
      states[k].add_joint_velocities_radps(0.8 * static_cast<double>(k));
    }
  }
  std::string lines;
  for (const auto& state : states) lines += to_json(state) + "\n";
  called.insert("StreamSpeedLimit");
  const Reply limits = post(http, "StreamSpeedLimit", lines, "", "application/x-ndjson");
  ASSERT_EQ(limits.status, 200) << limits.body;
  EXPECT_THAT(limits.content_type, HasSubstr("application/x-ndjson"));
  grpc::ClientContext stream_context;
  auto stream = stub->StreamSpeedLimit(&stream_context);
  std::vector<pb::SpeedLimitResponse> grpc_limits;
  for (const auto& state : states) {
    ASSERT_TRUE(stream->Write(state));
    ASSERT_TRUE(stream->Read(&grpc_limits.emplace_back()));
  }
  stream->WritesDone();
  ASSERT_TRUE(stream->Finish().ok());
  std::istringstream limit_lines(limits.body);
  std::size_t line_count = 0;
  for (std::string line; std::getline(limit_lines, line); ++line_count) {
    ASSERT_LT(line_count, grpc_limits.size());
    same(line, grpc_limits[line_count]);
  }
  EXPECT_EQ(line_count, states.size());
  EXPECT_EQ(grpc_limits[1].sequence(), 11u);
  EXPECT_FALSE(grpc_limits[0].has_limiting()) << "the first state stands still";
  EXPECT_GT(grpc_limits[2].max_ratio(), 0.0);
  EXPECT_EQ(grpc_limits[2].limiting().point(), "tip");
  // A JSON body where lines are expected, and a bad line, are named.
  const Reply wrong_type = post(http, "StreamSpeedLimit", lines);
  EXPECT_EQ(wrong_type.status, 400);
  EXPECT_THAT(error_of(wrong_type).at("message").get<std::string>(),
              HasSubstr("must be application/x-ndjson"));
  const Reply bad_line =
      post(http, "StreamSpeedLimit", lines + "{\"sequence\": \"x\"}\n", "", "application/x-ndjson");
  EXPECT_EQ(bad_line.status, 400);
  EXPECT_THAT(error_of(bad_line).at("message").get<std::string>(),
              HasSubstr("request body, line 4: not a safetymap.v1.SpeedLimitRequest"));

  pb::DeleteRobotRequest remove;
  remove.set_robot("planar_http");
  const auto deleted = from_json<pb::DeleteRobotResponse>(call("DeleteRobot", remove).body);
  EXPECT_EQ(deleted.robot_id(), registered.robot().id());

  // Every method of the descriptor, so every row of the method registry (MethodTable tests hold
  // them equal), was called above over both transports.
  const google::protobuf::ServiceDescriptor& service = rpc::service_descriptor();
  for (int i = 0; i < service.method_count(); ++i)
    EXPECT_TRUE(called.count(service.method(i)->name())) << service.method(i)->name();
}

// A status code, its name and the gRPC message, for the same bad requests over both.
TEST_F(JsonApi, ErrorsMapToHttpWithTheGrpcMessage) {
  auto http = client();
  auto stub = server_->stub();

  pb::GetRobotRequest get;
  get.set_robot("nobody");
  pb::GetRobotResponse robot;
  const grpc::Status not_found = stub->GetRobot(context().get(), get, &robot);
  ASSERT_EQ(not_found.error_code(), grpc::StatusCode::NOT_FOUND);
  Reply reply = post(http, "GetRobot", to_json(get));
  EXPECT_EQ(reply.status, 404);
  EXPECT_EQ(reply.content_type, "application/json; charset=utf-8");
  EXPECT_EQ(error_of(reply)["code"], 404);
  EXPECT_EQ(error_of(reply)["status"], "NOT_FOUND");
  EXPECT_EQ(error_of(reply)["message"], not_found.error_message());

  pb::QueryPointRequest query;
  query.set_robot("puma560");
  query.mutable_direction()->set_x(1);
  query.add_configurations()->add_joint_positions_rad(0.1);  // 1 of 6 joints
  pb::QueryPointResponse answer;
  const grpc::Status invalid = stub->QueryPoint(context().get(), query, &answer);
  ASSERT_EQ(invalid.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  reply = post(http, "QueryPoint", to_json(query));
  EXPECT_EQ(reply.status, 400);
  EXPECT_EQ(error_of(reply)["status"], "INVALID_ARGUMENT");
  EXPECT_EQ(error_of(reply)["message"], invalid.error_message());

  // Over a limit: RESOURCE_EXHAUSTED is 429, message naming the flag as over gRPC.
  pb::QueryPointRequest batch;
  batch.set_robot("puma560");
  batch.mutable_direction()->set_x(1);
  for (int c = 0; c < 1001; ++c) batch.add_configurations();
  const grpc::Status exhausted = stub->QueryPoint(context().get(), batch, &answer);
  ASSERT_EQ(exhausted.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  reply = post(http, "QueryPoint", to_json(batch));
  EXPECT_EQ(reply.status, 429);
  EXPECT_EQ(error_of(reply)["status"], "RESOURCE_EXHAUSTED");
  EXPECT_EQ(error_of(reply)["message"], exhausted.error_message());
  EXPECT_THAT(reply.body, HasSubstr("--max-batch"));

  // Another robot under a name in use: ALREADY_EXISTS is 409.
  pb::RegisterRobotRequest reg;
  reg.set_name("puma560");
  reg.set_urdf(kPlanarFingerUrdf);
  pb::RegisterRobotResponse registered;
  const grpc::Status exists = stub->RegisterRobot(context().get(), reg, &registered);
  reply = post(http, "RegisterRobot", to_json(reg));
  ASSERT_EQ(exists.error_code(), grpc::StatusCode::ALREADY_EXISTS);
  EXPECT_EQ(reply.status, 409);
  EXPECT_EQ(error_of(reply)["status"], "ALREADY_EXISTS");
  EXPECT_EQ(error_of(reply)["message"], exists.error_message());

  // Not proto3 JSON of the request: 400 naming the message type.
  reply = post(http, "GetRobot", R"({"robot": "puma560", "colour": "red"})");
  EXPECT_EQ(reply.status, 400);
  EXPECT_THAT(std::string(error_of(reply)["message"]),
              HasSubstr("request body: not a safetymap.v1.GetRobotRequest in proto3 JSON"));
  EXPECT_THAT(std::string(error_of(reply)["message"]), HasSubstr("colour"));
  reply = post(http, "GetRobot", "{nonsense");
  EXPECT_EQ(reply.status, 400);
  EXPECT_EQ(error_of(reply)["status"], "INVALID_ARGUMENT");

  // A name that is no method: 501 UNIMPLEMENTED.
  reply = post(http, "Frobnicate", "{}");
  EXPECT_EQ(reply.status, 501);
  EXPECT_EQ(error_of(reply)["status"], "UNIMPLEMENTED");
  EXPECT_THAT(std::string(error_of(reply)["message"]), HasSubstr("/v1/Frobnicate"));

  // Another content type than JSON is refused (no form post from another site).
  const auto form = http.Post("/v1/ListRobots", "robot=x", "application/x-www-form-urlencoded");
  ASSERT_TRUE(form);
  EXPECT_EQ(form->status, 400);
  EXPECT_THAT(form->body, HasSubstr("must be application/json"));
}

// A build that cannot start answers a plain JSON error, not a stream.
TEST_F(JsonApi, ABuildRefusedBeforeItStartsIsAJsonError) {
  auto http = client();
  pb::BuildMapRequest request;
  request.set_robot("nobody");
  const Reply reply = post(http, "BuildMap", to_json(request));
  EXPECT_EQ(reply.status, 404);
  EXPECT_EQ(reply.content_type, "application/json; charset=utf-8");
  EXPECT_EQ(error_of(reply)["status"], "NOT_FOUND");
}

TEST_F(JsonApi, CallsAreLoggedAndCounted) {
  auto http = client();
  const auto before = server_->log();
  httplib::Headers headers = {{"X-Request-Id", "http-call-7"}};
  const auto res = http.Post("/v1/ListRobots", headers, "{}", "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  const auto until = Clock::now() + std::chrono::seconds(10);
  while (server_->log().find("request_id=http-call-7") == std::string::npos &&
         Clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_THAT(server_->log(), HasSubstr("call method=ListRobots peer=http:127.0.0.1:"));
  EXPECT_THAT(server_->log(), HasSubstr("request_id=http-call-7"));
}

// Every answer, errors included, carries the security headers.
TEST_F(JsonApi, SecurityHeadersOnEveryAnswer) {
  for (const std::string& request :
       {std::string("GET / HTTP/1.1\r\nHost: " + host_of(port_) + "\r\nConnection: close\r\n\r\n"),
        std::string("GET /nothing-here HTTP/1.1\r\nHost: " + host_of(port_) +
                    "\r\nConnection: close\r\n\r\n"),
        std::string("POST /v1/ListRobots HTTP/1.1\r\nHost: " + host_of(port_) +
                    "\r\nContent-Type: "
                    "application/json\r\nContent-Length: 2\r\nConnection: close\r\n\r\n{}"),
        std::string("POST /v1/GetRobot HTTP/1.1\r\nHost: " + host_of(port_) +
                    "\r\nContent-Type: "
                    "application/json\r\nContent-Length: 2\r\nConnection: close\r\n\r\n{}")}) {
    const std::string reply = http(port_, request);
    EXPECT_THAT(reply, HasSubstr("\r\nContent-Security-Policy: default-src 'self'; script-src "
                                 "'self'; "))
        << request;
    EXPECT_THAT(reply, Not(HasSubstr("unsafe-inline"))) << request;
    EXPECT_THAT(reply, Not(HasSubstr("unsafe-eval"))) << request;
    EXPECT_THAT(reply, HasSubstr("\r\nX-Content-Type-Options: nosniff\r\n")) << request;
    EXPECT_THAT(reply, HasSubstr("\r\nReferrer-Policy: no-referrer\r\n")) << request;
    EXPECT_THAT(reply, Not(HasSubstr("Set-Cookie"))) << request;
    if (request.rfind("POST", 0) == 0) {
      EXPECT_THAT(reply, HasSubstr("\r\nCache-Control: no-store\r\n")) << request;
    }
  }
}

// ---- static files -----------------------------------------------------------------------

class StaticFiles : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    const std::string root = dir_->file("root");
    std::filesystem::create_directories(root + "/sub");
    write(root + "/index.html", "<!doctype html><title>index</title>");
    write(root + "/app.js", "export const x = 1;\n");
    write(root + "/style.css", "body { color: black; }\n");
    write(root + "/sub/page.html", "<p>sub</p>");
    write(root + "/big.js", "export const text = '" + std::string(8000, 'a') + "';\n");
    write(dir_->file("secret.txt"), "SECRET-OUTSIDE-THE-ROOT");
    std::filesystem::create_symlink(dir_->file("secret.txt"), root + "/link.txt");
    std::filesystem::create_directory_symlink(dir_->path(), root + "/up");
    server_ = new ServerProcess(*dir_, dir_->file("static.db"),
                                {"--http-listen", "127.0.0.1:0", "--http-root", root});
    port_ = http_port(server_->log());
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }
  static void write(const std::string& path, const std::string& text) {
    std::ofstream(path) << text;
  }
  static std::string get_raw(const std::string& target) {
    return http(port_, "GET " + target + " HTTP/1.1\r\nHost: " + host_of(port_) +
                           "\r\nConnection: close\r\n\r\n");
  }
  static TempDir* dir_;
  static ServerProcess* server_;
  static int port_;
};
TempDir* StaticFiles::dir_ = nullptr;
ServerProcess* StaticFiles::server_ = nullptr;
int StaticFiles::port_ = 0;

TEST_F(StaticFiles, FilesWithTheirContentTypes) {
  std::string reply = get_raw("/");
  EXPECT_THAT(reply, StartsWith("HTTP/1.1 200 OK\r\n"));
  EXPECT_THAT(reply, HasSubstr("\r\nContent-Type: text/html; charset=utf-8\r\n"));
  EXPECT_THAT(reply, HasSubstr("<title>index</title>"));
  reply = get_raw("/app.js");
  EXPECT_THAT(reply, HasSubstr("\r\nContent-Type: application/javascript; charset=utf-8\r\n"));
  reply = get_raw("/style.css");
  EXPECT_THAT(reply, HasSubstr("\r\nContent-Type: text/css; charset=utf-8\r\n"));
  reply = get_raw("/sub/page.html");
  EXPECT_THAT(reply, StartsWith("HTTP/1.1 200 OK\r\n"));
  EXPECT_THAT(reply, HasSubstr("<p>sub</p>"));
}

// Bodies of 1 KiB or more go gzip-compressed to a client that accepts it, as they are otherwise.
TEST_F(StaticFiles, LargeBodiesAreGzippedWhenAccepted) {
  const std::string plain = get_raw("/big.js");
  EXPECT_THAT(plain, StartsWith("HTTP/1.1 200 OK\r\n"));
  EXPECT_THAT(plain, Not(HasSubstr("Content-Encoding")));
  EXPECT_THAT(plain, HasSubstr(std::string(8000, 'a')));
  const std::string gzipped = http(port_, "GET /big.js HTTP/1.1\r\nHost: " + host_of(port_) +
                                              "\r\nAccept-Encoding: gzip, "
                                              "br\r\nConnection: close\r\n\r\n");
  EXPECT_THAT(gzipped, HasSubstr("\r\nContent-Encoding: gzip\r\n"));
  EXPECT_THAT(gzipped, HasSubstr("\r\nContent-Type: application/javascript; charset=utf-8\r\n"));
  const std::string body = gzipped.substr(gzipped.find("\r\n\r\n") + 4);
  EXPECT_LT(body.size(), 200u);
  EXPECT_EQ(body.substr(0, 2), "\x1f\x8b");    // the gzip magic
  httplib::Client client("127.0.0.1", port_);  // decompresses what it asked for
  const auto res = client.Get("/big.js", {{"Accept-Encoding", "gzip"}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->body, "export const text = '" + std::string(8000, 'a') + "';\n");
}

TEST_F(StaticFiles, NoPathLeavesTheRoot) {
  // Each target would name secret.txt (or a system file) if the server resolved it naively.
  for (const char* target : {"/../secret.txt",
                             "/%2e%2e/secret.txt",
                             "/%2E%2E/secret.txt",
                             "/..%2fsecret.txt",
                             "/..%2Fsecret.txt",
                             "/sub/../../secret.txt",
                             "/sub/%2e%2e/%2e%2e/secret.txt",
                             "/%2e%2e%2fsecret.txt",
                             "/..%5csecret.txt",
                             "/....//secret.txt",
                             "//etc/passwd",
                             "/%2fetc%2fpasswd",
                             "/%2Fetc/passwd",
                             "/link.txt",
                             "/up/secret.txt",
                             "/sub/..%00/secret.txt",
                             "/%00",
                             "/..",
                             "/.%2e/secret.txt",
                             "/../../../../../../etc/passwd"}) {
    const std::string reply = get_raw(target);
    EXPECT_THAT(reply, StartsWith("HTTP/1.1 4")) << target;
    EXPECT_THAT(reply, Not(HasSubstr("SECRET-OUTSIDE-THE-ROOT"))) << target;
    EXPECT_THAT(reply, Not(HasSubstr("root:x:0:0"))) << target;
    EXPECT_THAT(reply, HasSubstr("\r\nX-Content-Type-Options: nosniff\r\n")) << target;
  }
  // An absolute URL in the request line is not a file path either.
  EXPECT_THAT(get_raw("http://x/../secret.txt"), Not(HasSubstr("SECRET")));
}

TEST_F(StaticFiles, NoDirectoryListing) {
  for (const char* target : {"/sub", "/sub/", "/up/", "/./"}) {
    const std::string reply = get_raw(target);
    EXPECT_THAT(reply, StartsWith("HTTP/1.1 404 ")) << target;
    EXPECT_THAT(reply, Not(HasSubstr("page.html"))) << target;
  }
}

TEST_F(StaticFiles, OnlyGetAndHeadReachFiles) {
  const std::string reply = http(port_, "DELETE /app.js HTTP/1.1\r\nHost: " + host_of(port_) +
                                            "\r\nConnection: "
                                            "close\r\n\r\n");
  EXPECT_THAT(reply, StartsWith("HTTP/1.1 4"));
  EXPECT_THAT(std::filesystem::exists(dir_->file("root/app.js")), true);
}

// ---- flags, tokens, TLS -----------------------------------------------------------------

std::pair<int, std::string> refused(const std::vector<std::string>& flags) {
  TempDir dir;
  ServerProcess server(dir, dir.file("refused.db"), flags, WaitFor::kNothing);
  const int status = server.wait(20);
  return {status, server.log()};
}

TEST(HttpFlags, NonLoopbackNeedsAllowRemote) {
  auto [status, log] = refused({"--http-listen", "0.0.0.0:8080"});
  EXPECT_EQ(status, 2);
  EXPECT_THAT(log, HasSubstr("http-listen: '0.0.0.0:8080' is not a loopback address"));
  EXPECT_THAT(log, HasSubstr("add --http-allow-remote to serve it there"));
  std::tie(status, log) = refused({"--http-listen", "example.org:8080"});
  EXPECT_EQ(status, 2);
  EXPECT_THAT(log, HasSubstr("'example.org:8080' is not a loopback address"));
  std::tie(status, log) = refused({"--http-allow-remote"});
  EXPECT_EQ(status, 2);
  EXPECT_THAT(log, HasSubstr("http-allow-remote needs http-listen"));
  std::tie(status, log) = refused({"--http-root", "/tmp"});
  EXPECT_EQ(status, 2);
  EXPECT_THAT(log, HasSubstr("http-root needs http-listen"));
  std::tie(status, log) = refused({"--http-listen", "127.0.0.1:0", "--http-root", "/nonexistent"});
  EXPECT_EQ(status, 1);
  EXPECT_THAT(log, HasSubstr("http-root: '/nonexistent' is not a directory"));
}

TEST(HttpFlags, OffByDefaultAndAllowRemoteBindsAnyAddress) {
  {
    TempDir dir;
    ServerProcess server(dir, dir.file("plain.db"));
    EXPECT_THAT(server.log(), Not(HasSubstr("http_listening")));
  }
  TempDir dir;
  ServerProcess server(dir, dir.file("remote.db"),
                       {"--http-listen", "0.0.0.0:0", "--http-allow-remote"});
  std::smatch m;
  const std::string log = server.log();
  ASSERT_TRUE(std::regex_search(log, m, std::regex(R"(http_listening address=0\.0\.0\.0:(\d+))")))
      << log;
  httplib::Client client("127.0.0.1", std::stoi(m[1]));
  const auto res = client.Post("/v1/ListRobots", "{}", "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
}

TEST(HttpFlags, BodyLimitIsTheRequestLimit) {
  TempDir dir;
  ServerProcess server(dir, dir.file("limit.db"),
                       {"--http-listen", "127.0.0.1:0", "--no-shipped-robots", "--max-urdf-bytes",
                        "4096", "--max-request-bytes", "70000"});
  httplib::Client client("127.0.0.1", http_port(server.log()));
  pb::GetRobotRequest get;
  get.set_robot(std::string(70001, 'a'));
  const std::string body = to_json(get);
  ASSERT_GT(body.size(), 70000u);
  const auto res = client.Post("/v1/GetRobot", body, "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 413);
  const Json error = parse_json(res->body, "error");
  EXPECT_EQ(error["status"], "RESOURCE_EXHAUSTED");
  EXPECT_EQ(error["message"],
            "request body: larger than the largest request, 70000 bytes (--max-request-bytes)");
  // Under the limit, the field checks answer as over gRPC (the name is too long).
  get.set_robot(std::string(300, 'a'));
  const auto checked = client.Post("/v1/GetRobot", to_json(get), "application/json");
  ASSERT_TRUE(checked);
  pb::GetRobotResponse robot;
  const grpc::Status grpc_status = server.stub()->GetRobot(context().get(), get, &robot);
  ASSERT_EQ(grpc_status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_EQ(checked->status, 429);
  EXPECT_EQ(parse_json(checked->body, "error")["status"],
            rpc::status_code_name(grpc_status.error_code()));
  EXPECT_EQ(parse_json(checked->body, "error")["message"], grpc_status.error_message());
}

std::string write_tokens(const TempDir& dir, const std::string& text) {
  const std::string path = dir.file("tokens");
  std::ofstream(path) << text;
  ::chmod(path.c_str(), 0600);
  return path;
}

TEST(HttpAuth, TokensAndRolesAsOverGrpc) {
  TempDir dir;
  const std::string admin = "admin-token-0123456789abcdef";
  const std::string reader = "reader-token-0123456789abcdef";
  ServerProcess server(dir, dir.file("auth.db"),
                       {"--http-listen", "127.0.0.1:0", "--tokens-file",
                        write_tokens(dir, "admin " + admin + "\nreader " + reader + "\n")});
  httplib::Client client("127.0.0.1", http_port(server.log()));
  Reply reply = post(client, "ListRobots", "{}");
  EXPECT_EQ(reply.status, 401);
  EXPECT_EQ(error_of(reply)["status"], "UNAUTHENTICATED");
  EXPECT_EQ(error_of(reply)["message"],
            "missing credentials: send the metadata 'authorization: Bearer <token>'");
  reply = post(client, "ListRobots", "{}", "not-a-known-token-0123456789");
  EXPECT_EQ(reply.status, 401);
  EXPECT_EQ(error_of(reply)["message"],
            "authorization: the bearer token is not known to this server");
  EXPECT_EQ(post(client, "ListRobots", "{}", reader).status, 200);

  pb::RegisterRobotRequest reg;
  reg.set_name("planar_reader");
  reg.set_urdf(kPlanarUrdf);
  reply = post(client, "RegisterRobot", to_json(reg), reader);
  EXPECT_EQ(reply.status, 403);
  EXPECT_EQ(error_of(reply)["status"], "PERMISSION_DENIED");
  EXPECT_EQ(error_of(reply)["message"],
            "RegisterRobot needs the admin role; the token has the reader role");
  pb::BuildMapRequest build_request;
  build_request.set_robot("puma560");
  EXPECT_EQ(post(client, "BuildMap", to_json(build_request), reader).status, 403);
  EXPECT_EQ(post(client, "RegisterRobot", to_json(reg), admin).status, 200);
  // Static files need no token (they hold no data).
  const auto page = client.Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
}

TEST(HttpTls, HttpsWithTheGrpcCertificate) {
  TempDir dir;
  ASSERT_TRUE(make_certificates(dir));
  const std::string d = dir.path();
  ServerProcess server(dir, dir.file("tls.db"),
                       {"--http-listen", "127.0.0.1:0", "--tls-cert", d + "/server.pem",
                        "--tls-key", d + "/server.key"},
                       WaitFor::kPort);
  std::string log;
  const auto until = Clock::now() + std::chrono::seconds(20);
  while ((log = server.log()).find("http_listening") == std::string::npos && Clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_THAT(log, HasSubstr("tls=on"));
  httplib::SSLClient client("localhost", http_port(log));
  client.set_ca_cert_path((d + "/ca.pem").c_str());
  client.enable_server_certificate_verification(true);
  const auto res = client.Post("/v1/ListRobots", "{}", "application/json");
  ASSERT_TRUE(res) << httplib::to_string(res.error());
  EXPECT_EQ(res->status, 200);
  EXPECT_THAT(res->body, HasSubstr("puma560"));
  // Plain HTTP on the HTTPS port gets no answer.
  httplib::Client plain("127.0.0.1", http_port(log));
  const auto refused_plain = plain.Post("/v1/ListRobots", "{}", "application/json");
  EXPECT_TRUE(!refused_plain || refused_plain->status != 200);
}

// SIGTERM during a build streamed over HTTP: the stream ends with an error event saying that the
// server is shutting down (the build is cancelled, nothing stored), and the daemon exits 0.
TEST(HttpLifecycle, ShutdownEndsAStreamedBuildWithAnErrorEvent) {
  TempDir dir;
  ServerProcess server(dir, dir.file("stop.db"), {"--http-listen", "127.0.0.1:0"});
  httplib::Client client("127.0.0.1", http_port(server.log()));
  client.set_read_timeout(60, 0);
  pb::BuildMapRequest build_request;
  build_request.set_robot("puma560");
  *build_request.mutable_params() = small_map(1'000'000, 3);
  build_request.set_threads(1);
  httplib::Request req;
  req.method = "POST";
  req.path = "/v1/BuildMap";
  req.body = to_json(build_request);
  req.set_header("Content-Type", "application/json");
  std::string body;
  bool signalled = false;
  req.content_receiver = [&](const char* data, std::size_t length, std::uint64_t, std::uint64_t) {
    body.append(data, length);
    if (!signalled && body.find("event: progress") != std::string::npos) {
      signalled = true;
      server.signal(SIGTERM);
    }
    return true;
  };
  const auto res = client.send(req);
  ASSERT_TRUE(res) << httplib::to_string(res.error());
  EXPECT_TRUE(signalled) << body.substr(0, 500);
  const auto events = sse_events(body);
  ASSERT_FALSE(events.empty());
  EXPECT_EQ(events.back().first, "error");
  const Json error = parse_json(events.back().second, "error event");
  EXPECT_EQ(error["status"], "UNAVAILABLE");
  EXPECT_EQ(error["code"], 503);
  EXPECT_THAT(std::string(error["message"]), HasSubstr("safetymapd is shutting down"));
  EXPECT_EQ(server.wait(30), 0);
  EXPECT_THAT(server.log(), HasSubstr("call method=BuildMap peer=http:127.0.0.1:"));
}

}  // namespace
}  // namespace safetymap::testing
