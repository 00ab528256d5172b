// A full database (the --db-max-bytes limit stands in for a full disk: SQLite reports both as
// SQLITE_FULL) and a read-only database file, against the real server: a clear error to the
// caller, the server stays up and serves reads, and nothing stored before is damaged.
#include <gmock/gmock.h>
#include <sys/stat.h>

#include "fault_support.hpp"
#include "util/sha256.hpp"

namespace safetymap::testing {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr uid_t kNobody = 65534;

// A valid URDF of about `bytes` bytes (the planar robot plus an XML comment).
std::string padded_urdf(std::size_t bytes) {
  std::string urdf = planar_urdf(7);
  urdf.insert(urdf.find("<link"), "<!--" + std::string(bytes, 'x') + "-->");
  return urdf;
}

std::string map_checksums(const std::map<std::string, ListedMap>& maps) {
  std::string out;
  for (const auto& [key, map] : maps) out += key + "=" + map.checksum + "\n";
  return out;
}

TEST(DiskFull, WritesOverTheLimitAreResourceExhaustedAndNothingIsDamaged) {
  TempDir dir;
  const std::string db = dir.file("full.db");
  {
    ServerProcess server(dir, db);
    auto stub = server.stub();
    ASSERT_TRUE(build(*stub, "ur5e", small_map(1500, 1)).status.ok());
    ASSERT_TRUE(build(*stub, "panda", small_map(1200, 2)).status.ok());
    ASSERT_EQ(server.stop(), 0);
  }
  // Room for small rows, not for another map of 1500 samples (about 0.5 MB).
  const std::int64_t limit =
      static_cast<std::int64_t>(std::filesystem::file_size(db)) + (128 << 10);
  ServerProcess server(dir, db, {"--db-max-bytes", std::to_string(limit)});
  auto stub = server.stub();
  const auto before = listed_maps(*stub);
  ASSERT_EQ(before.size(), 2u);

  const BuildRun too_big = build(*stub, "puma560", small_map(1500, 3));
  EXPECT_EQ(too_big.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  const std::string limit_text =
      "the database may not grow beyond " + std::to_string(limit) + " bytes (--db-max-bytes)";
  EXPECT_THAT(too_big.status.error_message(),
              AllOf(HasSubstr("storage (full): insert map"), HasSubstr("database or disk is full"),
                    HasSubstr("(database " + db + ")"), HasSubstr(limit_text)));
  const grpc::Status big_robot = register_robot(*stub, "big", padded_urdf(400 << 10));
  EXPECT_EQ(big_robot.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(big_robot.error_message(),
              AllOf(HasSubstr("storage (full): insert robot"), HasSubstr(limit_text)));

  // Still up: it serves reads, small writes fit, and the stored maps verify unchanged.
  EXPECT_EQ(server.health_status(), health::HealthCheckResponse::SERVING);
  EXPECT_TRUE(register_robot(*stub, "small", planar_urdf(8)).ok());
  const auto during = listed_maps(*stub);
  EXPECT_EQ(map_checksums(during), map_checksums(before));
  EXPECT_EQ(read_maps(*stub, during), "");
  EXPECT_EQ(verify_maps(db, during), "");
  EXPECT_EQ(integrity_check(db), "ok");

  // Deleting a robot frees its map's pages; the same build then fits and is stored.
  ASSERT_TRUE(delete_robot(*stub, "ur5e").ok());
  const BuildRun fits = build(*stub, "puma560", small_map(1500, 3));
  ASSERT_TRUE(fits.status.ok()) << fits.status.error_message();
  const auto after = listed_maps(*stub);
  EXPECT_EQ(after.size(), 2u);
  EXPECT_EQ(after.at("panda/1200/2").checksum, before.at("panda/1200/2").checksum);
  EXPECT_EQ(verify_maps(db, after), "");
  EXPECT_EQ(read_maps(*stub, after), "");
  EXPECT_EQ(server.stop(), 0);
  EXPECT_EQ(integrity_check(db), "ok");
  EXPECT_LE(static_cast<std::int64_t>(std::filesystem::file_size(db)), limit);
}

TEST(DiskFull, LimitFlagIsChecked) {
  TempDir dir;
  ServerProcess server(dir, dir.file("x.db"), {"--db-max-bytes", "-5"}, WaitFor::kNothing);
  EXPECT_EQ(server.wait(30.0), 2);
  EXPECT_THAT(
      server.log(),
      HasSubstr(
          "db-max-bytes: '-5' is out of range; it must be an integer from 0 to 1125899906842624"));
}

// safetymapd run as an unprivileged user (root ignores file modes), with setpriv from
// util-linux; a non-root test runs it directly.
class UnprivilegedServer {
 public:
  UnprivilegedServer(const TempDir& dir, const std::string& db, const std::string& name)
      : log_path_(dir.file(name + ".log")), port_file_(dir.file(name + ".port")) {
    std::vector<std::string> args;
    if (getuid() == 0) {
      args = {"/usr/bin/setpriv", "--reuid=" + std::to_string(kNobody),
              "--regid=" + std::to_string(kNobody), "--clear-groups", "--"};
    }
    for (const std::string& a : {kServerBinary, std::string("--listen"), std::string("127.0.0.1:0"),
                                 std::string("--db"), db, std::string("--port-file"), port_file_}) {
      args.push_back(a);
    }
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    const int log_fd = ::open(log_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    pid_ = fork();
    if (pid_ == 0) {
      dup2(log_fd, 1);
      dup2(log_fd, 2);
      execv(argv[0], argv.data());
      _exit(127);
    }
    ::close(log_fd);
  }

  ~UnprivilegedServer() {
    if (exit_status_ < 0) {
      ::kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }

  /// Waits for the port file, then for health SERVING; false when the process ended first.
  bool wait_serving() {
    const auto until = Clock::now() + std::chrono::seconds(30);
    while (Clock::now() < until && exited() < 0) {
      if (port_ == 0 && std::filesystem::exists(port_file_))
        port_ = std::stoi(read_text(port_file_));
      if (port_ != 0 && health_status() == health::HealthCheckResponse::SERVING) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }

  /// The exit status once ended (128 + signal for a signal), else -1.
  int exited() {
    int status = 0;
    if (exit_status_ < 0 && waitpid(pid_, &status, WNOHANG) == pid_) {
      exit_status_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    }
    return exit_status_;
  }

  int stop() {
    ::kill(pid_, SIGTERM);
    const auto until = Clock::now() + std::chrono::seconds(20);
    while (exited() < 0 && Clock::now() < until)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    return exited();
  }

  int wait_exit() {
    const auto until = Clock::now() + std::chrono::seconds(30);
    while (exited() < 0 && Clock::now() < until)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    return exited();
  }

  std::unique_ptr<pb::SafetyMap::Stub> stub() const {
    return pb::SafetyMap::NewStub(grpc::CreateChannel("127.0.0.1:" + std::to_string(port_),
                                                      grpc::InsecureChannelCredentials()));
  }
  health::HealthCheckResponse::ServingStatus health_status() const {
    auto s = health::Health::NewStub(grpc::CreateChannel("127.0.0.1:" + std::to_string(port_),
                                                         grpc::InsecureChannelCredentials()));
    health::HealthCheckResponse response;
    if (!s->Check(context(1.0).get(), {}, &response).ok())
      return health::HealthCheckResponse::UNKNOWN;
    return response.status();
  }
  std::string log() const { return read_text(log_path_); }

 private:
  std::string log_path_, port_file_;
  pid_t pid_ = -1;
  int port_ = 0;
  int exit_status_ = -1;
};

class ReadOnly : public ::testing::Test {
 protected:
  void SetUp() override {
    // The port and log files are written by the unprivileged server: an open directory.
    ASSERT_EQ(chmod(dir_.path().c_str(), 0777), 0);
    std::filesystem::create_directory(data_);
    {
      ServerProcess server(dir_, db_);
      auto stub = server.stub();
      ASSERT_TRUE(build(*stub, "puma560", small_map(1000, 1)).status.ok());
      maps_ = listed_maps(*stub);
      ASSERT_EQ(server.stop(), 0);
    }
    ASSERT_FALSE(std::filesystem::exists(db_ + "-wal"));  // a clean shutdown removes it
    ASSERT_EQ(chmod(db_.c_str(), 0444), 0);
    file_before_ = sha256_hex(read_text(db_));
  }

  void TearDown() override {
    chmod(data_.c_str(), 0755);
    chmod(db_.c_str(), 0644);
  }

  TempDir dir_;
  const std::string data_ = dir_.file("data");
  const std::string db_ = data_ + "/ro.db";
  std::map<std::string, ListedMap> maps_;
  std::string file_before_;
};

// Decision: a database file the server may not write is served read-only (warning log line
// database_read_only); every write is FAILED_PRECONDITION naming the file.
TEST_F(ReadOnly, UnwritableFileIsServedReadOnly) {
  ASSERT_EQ(chmod(data_.c_str(), 0777), 0);  // SQLite may create the -wal and -shm files
  UnprivilegedServer server(dir_, db_, "readonly");
  ASSERT_TRUE(server.wait_serving()) << server.log();
  EXPECT_THAT(server.log(), AllOf(HasSubstr("database_read_only"), HasSubstr("db=" + db_),
                                  HasSubstr("the file is not writable")));
  auto stub = server.stub();

  // Reads, and requests that are answered from what is stored, work.
  EXPECT_EQ(map_checksums(listed_maps(*stub)), map_checksums(maps_));
  EXPECT_EQ(read_maps(*stub, maps_), "");
  const BuildRun stored = build(*stub, "puma560", small_map(1000, 1));
  ASSERT_TRUE(stored.status.ok()) << stored.status.error_message();
  EXPECT_TRUE(stored.result.from_cache());
  pb::QueryPointRequest one;
  one.set_robot("panda");
  auto* q = one.add_configurations()->mutable_joint_positions_rad();
  for (double v : {0.0, -0.5, 0.0, -2.0, 0.0, 1.8, 0.7}) q->Add(v);
  one.mutable_direction()->set_x(1.0);
  pb::QueryPointResponse answer;
  EXPECT_TRUE(stub->QueryPoint(context().get(), one, &answer).ok());
  const std::string puma = read_text(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf");
  EXPECT_TRUE(register_robot(*stub, "puma560", puma).ok());  // stored as is: nothing written
  // The same content under a new name adds the name: a write, refused.
  EXPECT_EQ(register_robot(*stub, "puma_again", puma).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);

  // Writes are refused with the file named.
  const std::string named = "is read-only (opened read-only)";
  const grpc::Status reg = register_robot(*stub, "new", planar_urdf(1));
  EXPECT_EQ(reg.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(reg.error_message(),
              AllOf(HasSubstr("put robot: the database " + db_), HasSubstr(named)));
  // Refused before computing: not one progress message for a map of many seconds.
  const BuildRun fresh = build(*stub, "puma560", small_map(200000, 2));
  EXPECT_EQ(fresh.status.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(fresh.messages, ::testing::IsEmpty());
  EXPECT_THAT(fresh.status.error_message(),
              AllOf(HasSubstr("put map: the database " + db_), HasSubstr(named)));
  const grpc::Status del = delete_robot(*stub, "ur5e");
  EXPECT_EQ(del.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(del.error_message(), HasSubstr("delete robot: the database " + db_));

  EXPECT_EQ(server.health_status(), health::HealthCheckResponse::SERVING);
  EXPECT_EQ(map_checksums(listed_maps(*stub)), map_checksums(maps_));
  EXPECT_EQ(server.stop(), 0) << server.log();
  EXPECT_EQ(sha256_hex(read_text(db_)), file_before_);
  EXPECT_EQ(integrity_check(db_), "ok");
}

// A read-only WAL database needs its -shm file; when that cannot be created either, the server
// refuses to start, naming the file and what to do.
TEST_F(ReadOnly, UnreadableWithoutItsSharedMemoryFileRefusesToStart) {
  if (getuid() != 0) GTEST_SKIP() << "needs root to make the directory unwritable for the server";
  ASSERT_EQ(chmod(data_.c_str(), 0755), 0);
  UnprivilegedServer server(dir_, db_, "nodir");
  EXPECT_EQ(server.wait_exit(), 1) << server.log();
  EXPECT_THAT(server.log(), AllOf(HasSubstr("database_failed"), HasSubstr("db=" + db_),
                                  HasSubstr(db_ + "-shm does not exist and cannot be created")));
  EXPECT_EQ(sha256_hex(read_text(db_)), file_before_);
}

}  // namespace
}  // namespace safetymap::testing
