#pragma once
// Test harness: starts the real safetymapd on a free loopback port with a temporary database,
// waits until its health says SERVING, and stops it with a signal. Also runs the CLI binary.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "grpc/health/v1/health.grpc.pb.h"
#include "safetymap/v1/safetymap.grpc.pb.h"
#include "tests/support/cli_run.hpp"

namespace safetymap::testing {

namespace pb = ::safetymap::v1;
namespace health = ::grpc::health::v1;
using Clock = std::chrono::steady_clock;

inline const std::string kServerBinary = std::string(SAFETYMAP_BINARY_DIR) + "/server/safetymapd";
/// safetymapd with the crash tests' fault injection (server/testing_main.cpp): started instead
/// of kServerBinary when the flags ask for it, as only it has the flag.
inline const std::string kTestingServerBinary =
    std::string(SAFETYMAP_BINARY_DIR) + "/server/safetymapd-testing";
inline constexpr const char* kFaultInjectionFlag = "--testing-fault-injection";

/// A fresh directory under the test temp dir, removed at destruction.
class TempDir {
 public:
  TempDir() {
    static std::atomic<int> counter{0};
    path_ = ::testing::TempDir() + "safetymap_server_" + std::to_string(getpid()) + "_" +
            std::to_string(counter++);
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  const std::string& path() const { return path_; }
  std::string file(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

inline std::string read_text(const std::string& path) {
  std::ifstream file(path);
  std::stringstream text;
  text << file.rdbuf();
  return text.str();
}

/// Sets a deadline on a fresh context.
inline std::unique_ptr<grpc::ClientContext> context(double seconds = 30) {
  auto c = std::make_unique<grpc::ClientContext>();
  c->set_deadline(std::chrono::system_clock::now() +
                  std::chrono::milliseconds(static_cast<long long>(seconds * 1000)));
  return c;
}

/// Polls `done` every 10 ms for at most `seconds` (a bounded wait); whether it came true.
template <typename Done>
bool eventually(Done&& done, double seconds = 20) {
  const auto until =
      Clock::now() + std::chrono::milliseconds(static_cast<long long>(seconds * 1e3));
  while (!done()) {
    if (Clock::now() > until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return true;
}

/// The port of the HTTP endpoint (--http-listen 127.0.0.1:0) from the server's log line.
inline int http_port(const std::string& log) {
  std::smatch m;
  if (!std::regex_search(log, m, std::regex(R"(http_listening address=127\.0\.0\.1:(\d+))"))) {
    ADD_FAILURE() << "no http_listening line in:\n" << log;
    return 0;
  }
  return std::stoi(m[1]);
}

/// The Host of a request to the HTTP endpoint on `port`.
inline std::string host_of(int port) {
  return "127.0.0.1:" + std::to_string(port);
}

/// How long the constructor waits: for health SERVING, for the port file, or not at all.
enum class WaitFor { kServing, kPort, kNothing };

class ServerProcess {
 public:
  /// Starts safetymapd with `--db db --listen 127.0.0.1:0` plus extra flags.
  ServerProcess(const TempDir& dir, std::string db, std::vector<std::string> extra = {},
                WaitFor wait = WaitFor::kServing)
      : log_path_(dir.file("safetymapd." + std::to_string(starts()++) + ".log")) {
    const std::string port_file = dir.file("port");
    std::filesystem::remove(port_file);
    const bool testing = std::find(extra.begin(), extra.end(), kFaultInjectionFlag) != extra.end();
    std::vector<std::string> args = {testing ? kTestingServerBinary : kServerBinary,
                                     "--listen",
                                     "127.0.0.1:0",
                                     "--db",
                                     db,
                                     "--port-file",
                                     port_file};
    args.insert(args.end(), extra.begin(), extra.end());
    spawn(args);
    if (wait == WaitFor::kNothing) return;
    const auto until = Clock::now() + std::chrono::seconds(30);
    while (!std::filesystem::exists(port_file)) {
      if (Clock::now() > until || !running()) {
        ADD_FAILURE() << "safetymapd did not start; log:\n" << log();
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    port_ = std::stoi(read_text(port_file));
    if (wait == WaitFor::kPort) return;
    while (health_status() != health::HealthCheckResponse::SERVING) {
      if (Clock::now() > until || !running()) {
        ADD_FAILURE() << "safetymapd is not SERVING; log:\n" << log();
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }

  ~ServerProcess() {
    if (pid_ > 0 && running()) stop(SIGTERM, 20.0);
  }

  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  int port() const { return port_; }
  pid_t pid() const { return pid_; }
  std::string log() const { return read_text(log_path_); }

  std::shared_ptr<grpc::Channel> channel() const {
    grpc::ChannelArguments arguments;
    arguments.SetMaxReceiveMessageSize(256 << 20);
    return grpc::CreateCustomChannel(address(), grpc::InsecureChannelCredentials(), arguments);
  }
  std::unique_ptr<pb::SafetyMap::Stub> stub() const { return pb::SafetyMap::NewStub(channel()); }

  /// grpc.health.v1 status, or UNKNOWN when the call fails.
  health::HealthCheckResponse::ServingStatus health_status(const std::string& service = "") const {
    auto s = health::Health::NewStub(channel());
    health::HealthCheckRequest request;
    request.set_service(service);
    health::HealthCheckResponse response;
    auto c = context(1.0);
    if (!s->Check(c.get(), request, &response).ok()) return health::HealthCheckResponse::UNKNOWN;
    return response.status();
  }

  void signal(int sig) const { ::kill(pid_, sig); }

  bool running() {
    if (exited_) return false;
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      exited_ = true;
      exit_status_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      return false;
    }
    return true;
  }

  /// Waits up to timeout_s for the process to end; returns its exit status (-1: still running).
  int wait(double timeout_s) {
    const auto until =
        Clock::now() + std::chrono::milliseconds(static_cast<long long>(timeout_s * 1000));
    while (running()) {
      if (Clock::now() > until) return -1;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return exit_status_;
  }

  /// Sends sig and waits; kills with SIGKILL after timeout_s. Returns the exit status.
  int stop(int sig = SIGTERM, double timeout_s = 20.0) {
    if (!running()) return exit_status_;
    signal(sig);
    const int status = wait(timeout_s);
    if (status >= 0) return status;
    ADD_FAILURE() << "safetymapd did not stop within " << timeout_s << " s; killing it";
    ::kill(pid_, SIGKILL);
    return wait(10.0);
  }

 private:
  static int& starts() {
    static int n = 0;
    return n;
  }

  void spawn(const std::vector<std::string>& args) {
    std::vector<char*> argv;
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    const int log_fd = ::open(log_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int null_fd = ::open("/dev/null", O_RDWR);
    pid_ = fork();
    if (pid_ == 0) {
      dup2(null_fd, 0);
      dup2(null_fd, 1);
      dup2(log_fd, 2);
      execv(argv[0], argv.data());
      _exit(127);
    }
    ::close(log_fd);
    ::close(null_fd);
    ASSERT_GT(pid_, 0) << "fork failed";
  }

  std::string log_path_;
  pid_t pid_ = -1;
  int port_ = 0;
  bool exited_ = false;
  int exit_status_ = -1;
};

/// The map parameters of the tests' small maps.
inline pb::MapParameters small_map(std::int64_t samples = 2000, std::uint64_t seed = 1) {
  pb::MapParameters p;
  p.set_samples(samples);
  p.set_seed(seed);
  return p;
}

/// Runs BuildMap to its end; returns the status, the messages and the result.
struct BuildRun {
  grpc::Status status;
  std::vector<pb::BuildMapResponse> messages;
  pb::BuildResult result;
};

inline BuildRun build(pb::SafetyMap::Stub& stub, const std::string& robot,
                      const pb::MapParameters& params, double deadline_s = 120) {
  pb::BuildMapRequest request;
  request.set_robot(robot);
  *request.mutable_params() = params;
  auto c = context(deadline_s);
  auto reader = stub.BuildMap(c.get(), request);
  BuildRun run;
  pb::BuildMapResponse message;
  while (reader->Read(&message)) {
    run.messages.push_back(message);
    if (message.has_result()) run.result = message.result();
  }
  run.status = reader->Finish();
  return run;
}

inline const std::string kPlanarUrdf =
    "<robot name='planar'><link name='b'/><joint name='j1' type='revolute'><parent link='b'/>"
    "<child link='l1'/><axis xyz='0 0 1'/><limit lower='-3' upper='3' effort='1' velocity='1'/>"
    "</joint><link name='l1'><inertial><origin xyz='0.4 0 0'/><mass value='1'/><inertia "
    "ixx='0.01' ixy='0' ixz='0' iyy='0.01' iyz='0' izz='0.01'/></inertial></link><joint name='j2' "
    "type='revolute'><parent link='l1'/><child link='l2'/><origin xyz='0.4 0 0'/><axis xyz='0 0 "
    "1'/><limit lower='-3' upper='3' effort='1' velocity='2'/></joint><link name='l2'><inertial>"
    "<origin xyz='0.3 0 0'/><mass value='1'/><inertia ixx='0.01' ixy='0' ixz='0' iyy='0.01' "
    "iyz='0' izz='0.01'/></inertial></link></robot>";

/// kPlanarUrdf with a finger on l2 (a revolute joint off the path to the tip l2, held).
inline const std::string kPlanarFingerUrdf =
    kPlanarUrdf.substr(0, kPlanarUrdf.rfind("</robot>")) +
    "<link name='finger'><inertial><origin xyz='0.05 0 0'/><mass value='0.2'/><inertia "
    "ixx='1e-4' ixy='0' ixz='0' iyy='1e-4' iyz='0' izz='1e-4'/></inertial></link><joint "
    "name='finger_joint' type='revolute'><parent link='l2'/><child link='finger'/><origin "
    "xyz='0.3 0 0'/><axis xyz='0 0 1'/><limit lower='-1' upper='1' effort='1' "
    "velocity='1'/></joint></robot>";

}  // namespace safetymap::testing
