// Names, ids and messages against the real safetymapd and CLI: a busy port stops the server, every
// numeric flag has a range, NOT_FOUND suggests a few close names within a bounded status
// message, the robot name grammar, and ids and vectors reported as given.
#include <gmock/gmock.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "server_harness.hpp"
#include "storage/sqlite/sqlite_store.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
using ::testing::StartsWith;

constexpr std::size_t kMaxStatusBytes = 2048;  // server/status.hpp kMaxStatusMessageBytes

// The planar URDF under another <robot name>, so that each robot has its own content.
std::string planar_urdf(const std::string& robot) {
  std::string urdf = kPlanarUrdf;
  const std::string from = "<robot name='planar'>";
  urdf.replace(urdf.find(from), from.size(), "<robot name='" + robot + "'>");
  return urdf;
}

grpc::Status register_robot(pb::SafetyMap::Stub& stub, const std::string& name,
                            const std::string& urdf, pb::RegisterRobotResponse* out = nullptr) {
  pb::RegisterRobotRequest request;
  request.set_name(name);
  request.set_urdf(urdf);
  pb::RegisterRobotResponse response;
  return stub.RegisterRobot(context().get(), request, out ? out : &response);
}

grpc::Status get_robot(pb::SafetyMap::Stub& stub, const std::string& robot,
                       pb::GetRobotResponse* out = nullptr) {
  pb::GetRobotRequest request;
  request.set_robot(robot);
  pb::GetRobotResponse response;
  return stub.GetRobot(context().get(), request, out ? out : &response);
}

bool has_control_byte(const std::string& text) {
  for (const char c : text) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7F) return true;
  }
  return false;
}

TEST(BusyPort, ASecondServerOnAPortInUseExitsNamingTheAddress) {
  TempDir dir;
  ServerProcess first(dir, dir.file("first.db"));
  ServerProcess second(dir, dir.file("second.db"), {"--listen", first.address()},
                       WaitFor::kNothing);
  EXPECT_EQ(second.wait(30.0), 1);
  EXPECT_THAT(second.log(),
              HasSubstr("cannot listen on " + first.address() + ": the address is in use"));
  // The first server keeps the port to itself and still answers.
  EXPECT_EQ(first.health_status(), health::HealthCheckResponse::SERVING);
  pb::ListRobotsResponse robots;
  auto c = context();
  ASSERT_TRUE(first.stub()->ListRobots(c.get(), pb::ListRobotsRequest(), &robots).ok());
  EXPECT_EQ(robots.robots_size(), 3);
}

TEST(NumericFlags, OutOfRangeValuesStopTheServerNamingFlagValueAndRange) {
  TempDir dir;
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--threads", "100000"},
       "threads: '100000' is out of range; it must be an integer from 0 to 1024"},
      {{"--build-threads", "-1"},
       "build-threads: '-1' is out of range; it must be an integer from 0 to 1024"},
      {{"--trajectory-threads", "257"},
       "trajectory-threads: '257' is out of range; it must be an integer from 0 to 256"},
      {{"--max-queue", "99999999999999999999"},
       "max-queue: '99999999999999999999' is out of range; it must be an integer from 1 to "
       "1000000"},
      {{"--max-message-bytes", "3000000000"},
       "max-message-bytes: '3000000000' is out of range; it must be an integer from 1024 to "
       "2147483647"},
      {{"--max-samples", "0"},
       "max-samples: '0' is out of range; it must be an integer from 1 to 1000000000"},
      {{"--max-name-bytes", "70000"},
       "max-name-bytes: '70000' is out of range; it must be an integer from 1 to 65536"},
      {{"--map-cache-bytes", "1e9"},
       "map-cache-bytes: '1e9' must be an integer from 0 to 1125899906842624"},
      {{"--db-max-bytes", " 5"},
       "db-max-bytes: ' 5' must be an integer from 0 to 1125899906842624"},
      {{"--shutdown-grace", "1e9"},
       "shutdown-grace: '1e9' is out of range; it must be a number of seconds from 0 to 3600"},
  };
  for (const auto& [flags, message] : cases) {
    ServerProcess server(dir, dir.file("flags.db"), flags, WaitFor::kNothing);
    EXPECT_EQ(server.wait(20.0), 2) << message;
    EXPECT_THAT(server.log(), HasSubstr(message));
  }
  // A config file's value is checked the same way.
  std::ofstream(dir.file("config.json")) << R"({"threads": 5000})";
  ServerProcess server(dir, dir.file("flags.db"), {"--config", dir.file("config.json")},
                       WaitFor::kNothing);
  EXPECT_EQ(server.wait(20.0), 2);
  EXPECT_THAT(server.log(),
              HasSubstr("threads: '5000' is out of range; it must be an integer from 0 to 1024"));
}

class Names : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    server_ = new ServerProcess(*dir_, dir_->file("names.db"));
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }
  void SetUp() override { stub_ = server_->stub(); }

  void expect_refused_name(const std::string& name, const std::string& message) {
    const grpc::Status status = register_robot(*stub_, name, planar_urdf("refused"));
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << message;
    EXPECT_EQ(status.error_message(), message);
  }

  static TempDir* dir_;
  static ServerProcess* server_;
  std::unique_ptr<pb::SafetyMap::Stub> stub_;
};

TempDir* Names::dir_ = nullptr;
ServerProcess* Names::server_ = nullptr;

TEST_F(Names, EveryHostileNameClassIsRefusedNamingTheFieldWithTheValueEscaped) {
  expect_refused_name("arm\nINFO forged",
                      "name 'arm\\nINFO forged': contains the control character U+000A (byte 3)");
  expect_refused_name(std::string("arm\0x", 5),
                      "name 'arm\\u{0000}x': contains the control character U+0000 (byte 3)");
  expect_refused_name("arm\x1b[31m",
                      "name 'arm\\u{001B}[31m': contains the control character U+001B (byte 3)");
  expect_refused_name("arm\xC2\x85",
                      "name 'arm\\u{0085}': contains the control character U+0085 (byte 3)");
  expect_refused_name(
      "arm\xE2\x80\xAEtxt.exe",
      "name 'arm\\u{202E}txt.exe': contains the invisible format or bidirectional character "
      "U+202E (byte 3)");
  expect_refused_name(
      "a\xE2\x80\x8B"
      "b",
      "name 'a\\u{200B}b': contains the invisible format or bidirectional character U+200B "
      "(byte 1)");
  // Bytes that are not UTF-8 never reach a handler: proto3 refuses them in a string field
  // (tests/engine/robot_names_test.cpp checks the grammar's own UTF-8 check).
  EXPECT_FALSE(register_robot(*stub_, "arm\xFF", planar_urdf("refused")).ok());
  expect_refused_name("   ", "name '   ': starts with whitespace");
  expect_refused_name(" arm", "name ' arm': starts with whitespace");
  expect_refused_name("arm ", "name 'arm ': ends with whitespace");
  expect_refused_name("arm\xC2\xA0", "name 'arm\xC2\xA0': ends with whitespace");  // no-break space
  expect_refused_name("", "name: a robot needs a name");
  expect_refused_name("0042", "name '0042': is all digits; names must not look like ids");
  // Nothing was stored; printable names in any script are accepted.
  for (const std::string name :
       {"bras-\xC3\xA9l\xC3\xA8ve 2", "\xE6\x9C\xBA\xE6\xA2\xB0\xE8\x87\x82", "it's a\\b"}) {
    pb::RegisterRobotResponse response;
    ASSERT_TRUE(
        register_robot(*stub_, name, planar_urdf("ok" + std::to_string(name.size())), &response)
            .ok())
        << name;
    EXPECT_EQ(response.robot().name(), name);
  }
}

TEST_F(Names, TheCliLocalCommandsApplyTheSameGrammar) {
  // `local build-map --urdf` names the robot after the file's stem.
  const std::string urdf = dir_->file("arm .urdf");
  std::ofstream(urdf) << planar_urdf("local");
  const CliRun r = run_cli("local build-map --db " + dir_->file("local_names.db") + " --urdf '" +
                           urdf + "' --samples 100");
  EXPECT_NE(r.status, 0);
  EXPECT_THAT(r.err, HasSubstr("name 'arm ': ends with whitespace"));
}

TEST_F(Names, NamesAreUniqueRegardlessOfLetterCase) {
  pb::RegisterRobotResponse first;
  ASSERT_TRUE(register_robot(*stub_, "Case_Arm", planar_urdf("case_a"), &first).ok());
  const grpc::Status status = register_robot(*stub_, "case_arm", planar_urdf("case_b"));
  EXPECT_EQ(status.error_code(), grpc::StatusCode::ALREADY_EXISTS);
  EXPECT_THAT(status.error_message(),
              HasSubstr("robot name 'case_arm' differs only in letter case from robot " +
                        std::to_string(first.robot().id()) +
                        " 'Case_Arm'; names are unique regardless of case"));
  // The same content under a case variant would be a second name equal up to case: refused too
  // (a name that register accepted must exist as given).
  const grpc::Status variant = register_robot(*stub_, "CASE_ARM", planar_urdf("case_a"));
  EXPECT_EQ(variant.error_code(), grpc::StatusCode::ALREADY_EXISTS);
  EXPECT_THAT(variant.error_message(),
              HasSubstr("robot name 'CASE_ARM' differs only in letter case from robot " +
                        std::to_string(first.robot().id()) + " 'Case_Arm'"));
  // Under another name it is the same robot, which now also answers to that name.
  pb::RegisterRobotResponse again;
  ASSERT_TRUE(register_robot(*stub_, "case_cell", planar_urdf("case_a"), &again).ok());
  EXPECT_EQ(again.robot().id(), first.robot().id());
  EXPECT_EQ(again.robot().name(), "Case_Arm");
  ASSERT_EQ(again.robot().other_names_size(), 1);
  EXPECT_EQ(again.robot().other_names(0), "case_cell");
  // Every RPC taking `robot` accepts the other name; ListRobots lists the robot once; deleting
  // it by either name removes both.
  pb::GetRobotResponse got;
  ASSERT_TRUE(get_robot(*stub_, "case_cell", &got).ok());
  EXPECT_EQ(got.robot().id(), first.robot().id());
  EXPECT_EQ(got.robot().other_names_size(), 1);
  pb::ListRobotsResponse list;
  ASSERT_TRUE(stub_->ListRobots(context().get(), pb::ListRobotsRequest(), &list).ok());
  EXPECT_EQ(std::count_if(list.robots().begin(), list.robots().end(),
                          [&](const pb::Robot& r) { return r.id() == first.robot().id(); }),
            1);
  pb::DeleteRobotRequest remove;
  remove.set_robot("case_cell");
  pb::DeleteRobotResponse removed;
  ASSERT_TRUE(stub_->DeleteRobot(context().get(), remove, &removed).ok());
  EXPECT_EQ(removed.robot_id(), first.robot().id());
  EXPECT_EQ(get_robot(*stub_, "Case_Arm").error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(get_robot(*stub_, "case_cell").error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(Names, NotFoundSuggestsAtMostThreeCloseNamesInABoundedMessage) {
  // 60 robots with 250-byte names, all within a few edits of each other: listing them all
  // would take 15 kB, beyond the client's 8 KiB metadata limit.
  std::vector<std::string> names;
  for (int i = 0; i < 60; ++i) {
    char prefix[16];
    std::snprintf(prefix, sizeof(prefix), "cell_%02d_", i);
    names.push_back(prefix + std::string(250 - 8, 'q'));
    ASSERT_TRUE(register_robot(*stub_, names.back(), planar_urdf("cell" + std::to_string(i))).ok());
  }
  std::string mistyped = names[7];
  mistyped.back() = 'z';
  const grpc::Status status = get_robot(*stub_, mistyped);
  ASSERT_EQ(status.error_code(), grpc::StatusCode::NOT_FOUND)
      << status.error_message().substr(0, 200);
  const std::string& message = status.error_message();
  EXPECT_LE(message.size(), kMaxStatusBytes);
  EXPECT_THAT(message, StartsWith("robot '" + mistyped + "' does not exist; did you mean '" +
                                  names[7] + "', '"));
  EXPECT_EQ(occurrences(message, "'cell_"), 1u + 3u);  // the name asked for and three suggestions
  EXPECT_THAT(message, Not(HasSubstr("bytes cut")));

  // A short name nobody is close to.
  const grpc::Status far = get_robot(*stub_, "zzzz_unknown");
  EXPECT_EQ(far.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(far.error_message(),
              HasSubstr("robot 'zzzz_unknown' does not exist; no registered name is close to it"));
}

TEST_F(Names, EchoedNamesCannotCutOrForgeAStatusMessage) {
  const grpc::Status nul = get_robot(*stub_, std::string("ghost\0tail", 10));
  EXPECT_EQ(nul.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(nul.error_message(), StartsWith("robot 'ghost\\u{0000}tail' does not exist"));
  const grpc::Status forged = get_robot(*stub_, "ghost\r\nINFO done\xE2\x80\xAE");
  EXPECT_EQ(forged.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(forged.error_message(),
              StartsWith("robot 'ghost\\r\\nINFO done\\u{202E}' does not exist"));
  EXPECT_FALSE(has_control_byte(forged.error_message()));
  // 256 control characters escape to 2 kB: the message is cut to the bound, saying so.
  const grpc::Status huge = get_robot(*stub_, std::string(256, '\x01'));
  EXPECT_EQ(huge.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_LE(huge.error_message().size(), kMaxStatusBytes);
  EXPECT_GE(huge.error_message().size(), kMaxStatusBytes - 40);
  EXPECT_THAT(huge.error_message(), StartsWith("robot '\\u{0001}\\u{0001}"));
  EXPECT_THAT(huge.error_message(), HasSubstr(" bytes cut)"));
  EXPECT_FALSE(has_control_byte(huge.error_message()));
}

TEST_F(Names, OutOfRangeIdsAreReportedAsGiven) {
  const grpc::Status status = get_robot(*stub_, "9223372036854775808");
  EXPECT_EQ(status.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(
      status.error_message(),
      "robot '9223372036854775808': no robot has this name, and as an id it is out of range (1 to "
      "9223372036854775807)");
  const CliRun query = run_cli("query --server " + server_->address() +
                               " --robot 9223372036854775808 --u 1,0,0 --q 0,0,0,0,0,0");
  EXPECT_NE(query.status, 0);
  EXPECT_THAT(
      query.err,
      HasSubstr(
          "robot '9223372036854775808': no robot has this name, and as an id it is out of range"));
}

TEST_F(Names, CliIntegerFlagsAreRefusedAsTyped) {
  const std::string server = " --server " + server_->address();
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"map --map 9223372036854775808",
       "--map: '9223372036854775808' is out of range; it must be an integer from 1 to "
       "9223372036854775807"},
      {"map --map 0",
       "--map: '0' is out of range; it must be an integer from 1 to 9223372036854775807"},
      {"map --map 1e3",
       "--map: '1e3' is not an integer; it must be an integer from 1 to 9223372036854775807"},
      {"map --map 1 --cuboid 4294967296",
       "--cuboid: '4294967296' is out of range; it must be an integer from 0 to 2147483647"},
      {"map --map 1 --cuboid 1.5",
       "--cuboid: '1.5' is not an integer; it must be an integer from 0 to 2147483647"},
      {"map --map 1 --direction-index -1",
       "--direction-index: '-1' is out of range; it must be an integer from 0 to 2147483647"},
      {"build-map --robot puma560 --seed 18446744073709551616",
       "--seed: '18446744073709551616' is out of range; it must be an integer from 0 to "
       "18446744073709551615"},
      {"build-map --robot puma560 --seed -1",
       "--seed: '-1' is out of range; it must be an integer from 0 to 18446744073709551615"},
  };
  for (const auto& [args, message] : cases) {
    const CliRun r = run_cli(args + server);
    EXPECT_EQ(r.status, 2) << args << "\n" << r.err;
    EXPECT_THAT(r.err, HasSubstr(message)) << args;
  }
  const CliRun local = run_cli("local payload-map --db " + dir_->file("local.db") +
                               " --map 9223372036854775808 --payload-mass 2");
  EXPECT_NE(local.status, 0);
  EXPECT_THAT(local.err, HasSubstr("--map: '9223372036854775808' is out of range"));
}

TEST_F(Names, DirectionsNearTheLargestDoubleAreNormalisedWithoutOverflow) {
  auto query = [&](double x, double y, double z, pb::QueryPointResponse* response) {
    pb::QueryPointRequest request;
    request.set_robot("puma560");
    const std::vector<double> q = {0.3, 0.8, -1.2, 0.4, 0.9, 0.2};
    request.add_configurations()->mutable_joint_positions_rad()->Add(q.begin(), q.end());
    request.mutable_direction()->set_x(x);
    request.mutable_direction()->set_y(y);
    request.mutable_direction()->set_z(z);
    return stub_->QueryPoint(context().get(), request, response);
  };
  // |u| = 2.4e308 is beyond the largest double; the direction is that of (1, 1, 0).
  pb::QueryPointResponse huge, unit;
  const grpc::Status status = query(1.7e308, 1.7e308, 0, &huge);
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_TRUE(query(1, 1, 0, &unit).ok());
  const double expected = unit.results(0).tip().reflected_mass().mass_kg();
  EXPECT_NEAR(huge.results(0).tip().reflected_mass().mass_kg(), expected, 1e-12 * expected);
  // Too short a direction is reported with the field and the value as given.
  pb::QueryPointResponse none;
  const grpc::Status tiny = query(1e-300, 0, 0, &none);
  EXPECT_EQ(tiny.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(tiny.error_message(),
            "direction = (1e-300, 0, 0): its length is below 1e-12, too short to give a direction");
}

TEST(StoredNames, NamesFromOlderBuildsAreReportedAtStartAndStayReachableById) {
  TempDir dir;
  const std::string db = dir.file("old.db");
  std::int64_t bad_id = 0;
  {
    // The store itself takes any non-empty name, as builds before the name grammar did.
    storage::SqliteStore store(db);
    storage::NewRobot robot;
    robot.name = "old\narm";
    robot.urdf = planar_urdf("old");
    robot.overrides_json = "{}";
    bad_id = store.put_robot(robot).id;
    robot.name = "good_arm";
    robot.urdf = planar_urdf("good");
    store.put_robot(robot);
  }
  ServerProcess server(dir, db);
  const std::string log = server.log();
  EXPECT_THAT(log, HasSubstr("robot_name_nonconforming robot_id=" + std::to_string(bad_id)));
  EXPECT_THAT(log, HasSubstr("name 'old\\\\narm': contains the control character U+000A"));
  EXPECT_EQ(occurrences(log, "robot_name_nonconforming"), 1u);
  pb::GetRobotResponse response;
  ASSERT_TRUE(get_robot(*server.stub(), std::to_string(bad_id), &response).ok());
  EXPECT_EQ(response.robot().name(), "old\narm");  // kept as stored
}

}  // namespace
}  // namespace safetymap::testing
