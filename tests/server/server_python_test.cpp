// The Python example client (client/python on the safetymap package of the build tree,
// build/proto/python: Debian's python3-grpcio with generated stubs) against the real server, and
// server reflection on and off.
#include <gmock/gmock.h>

#include "core/common/json.hpp"
#include "engine/service.hpp"
#include "server_harness.hpp"
#include "storage/sqlite/sqlite_store.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;

// Debian's interpreter: its dist-packages hold python3-grpcio (a PATH python may not).
const std::string kPython =
    std::filesystem::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";

CliRun run_python(const std::string& args) {
  const std::string err =
      ::testing::TempDir() + "python_stderr_" + std::to_string(getpid()) + ".txt";
  const std::string command = "PYTHONPATH=" + std::string(SAFETYMAP_PYTHON_STUBS_DIR) + " " +
                              kPython + " " + args + " 2>" + err;
  CliRun r;
  FILE* pipe = popen(command.c_str(), "r");
  char buffer[4096];
  while (std::size_t n = fread(buffer, 1, sizeof(buffer), pipe)) r.out.append(buffer, n);
  const int raw = pclose(pipe);
  r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  r.err = read_text(err);
  return r;
}

bool python_has_grpc() {
  return run_python("-c 'import grpc'").status == 0;
}

TEST(Python, ExampleClientAgainstTheServer) {
  if (!python_has_grpc()) GTEST_SKIP() << "python3-grpcio is not installed";
  TempDir dir;
  ServerProcess server(dir, dir.file("python.db"));
  const CliRun r = run_python(std::string(SAFETYMAP_SOURCE_DIR) +
                              "/client/python/safetymap_example.py --server " + server.address());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("robot 1 puma560: 6 joints, base -> flange"));
  EXPECT_THAT(r.out, HasSubstr("samples in"));
  EXPECT_THAT(r.err, HasSubstr("building 100%"));

  // The JSON summary matches the engine in-process.
  const std::string last = r.out.substr(r.out.rfind('{'));
  const Json summary = parse_json(last, "summary");
  storage::SqliteStore store(":memory:");
  engine::Service reference(store);
  reference.register_shipped_robots();
  engine::QueryRequest query;
  query.u = Vec3::UnitX();
  query.payload = Payload{2.0, Vec3(0.05, 0.01, 0.015), Vec3(0.2, 0.3, 0.4).asDiagonal(), {}};
  query.points = {{"tool", Vec3(0, 0, 0.1)}};
  VecX q(6);
  q << 0.3, 0.8, -1.2, 0.4, 0.9, 0.2;
  const engine::QueryResult want = reference.query(reference.robot("puma560").record.id, q, query);
  EXPECT_EQ(summary.at("tip_reflected_mass_kg").get<double>(),
            want.tip_mass.mass_kg);  // repr round-trips
  EXPECT_EQ(summary.at("tool_reflected_mass_kg").get<double>(), want.point_mass[0].mass_kg);
  EXPECT_EQ(summary.at("omega_free_mps").get<double>(), want.tip.modes.omega_free.velocity_mps);
  EXPECT_EQ(
      summary.at("hand_safe_velocity_mps").get<double>(),
      safe_velocity(want.tip_mass.mass_kg, "hand_fingers", ContactType::kTransient).v_max_m_per_s);
  EXPECT_EQ(summary.at("cells").get<double>(), 6);
}

TEST(Python, ReflectionOnlyWhenAskedFor) {
  if (!python_has_grpc()) GTEST_SKIP() << "python3-grpcio is not installed";
  const std::string script =
      std::string(SAFETYMAP_SOURCE_DIR) + "/tests/server/reflection_check.py ";
  TempDir dir;
  {
    ServerProcess server(dir, dir.file("reflection.db"));
    const CliRun r = run_python(script + server.address());
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(r.out, "UNIMPLEMENTED\n");
  }
  ServerProcess server(dir, dir.file("reflection.db"), {"--reflection"});
  const CliRun r = run_python(script + server.address());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("safetymap.v1.SafetyMap"));
}

}  // namespace
}  // namespace safetymap::testing
