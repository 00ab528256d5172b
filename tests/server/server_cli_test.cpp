// The safetymap CLI's remote commands against the real server, run as a user would:
// tables, --json and --csv, exit codes with the server's message, and `query --json` equal to
// `local query --json`.
#include <gmock/gmock.h>

#include <algorithm>

#include "server_harness.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
using ::testing::StartsWith;

class Cli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    server_ = new ServerProcess(*dir_, dir_->file("cli.db"));
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }
  static CliRun cli(const std::string& args) {
    return run_cli(args + " --server " + server_->address());
  }
  static TempDir* dir_;
  static ServerProcess* server_;
};
TempDir* Cli::dir_ = nullptr;
ServerProcess* Cli::server_ = nullptr;

const std::string kPaperPayload =
    "--payload-mass 2 --payload-com 0.05,0.01,0.015 --payload-inertia 0.2,0.3,0.4,0,0,0";

TEST_F(Cli, RobotsAsTableJsonAndCsv) {
  CliRun r = cli("robots");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, StartsWith("id  name     dof  base"));
  EXPECT_THAT(r.out, HasSubstr("puma560  6"));
  r = cli("robots --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("\"name\":\"panda\""));
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 3);
  r = cli("robots --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out,
              StartsWith("id,name,dof,base,tip,maps,other_names\r\n1,puma560,6,base,flange,"));
  r = cli("robots --robot ur5e");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("robot 3 'ur5e': 6 joints, base -> tool0"));
  EXPECT_THAT(r.out, HasSubstr("shoulder_pan_joint"));
}

TEST_F(Cli, RegisterAndDelete) {
  const std::string path = dir_->file("planar.urdf");
  std::ofstream(path) << kPlanarUrdf;
  CliRun r = cli("register --urdf " + path +
                 " --name planar_cli --velocity-limit j1=0.5 --armature j2=0.01");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("'planar_cli': 2 joints, b -> l2"));
  r = cli("robots --robot planar_cli --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("j1,revolute,-3,3,0.5,0,0\r\n"));
  EXPECT_THAT(r.out, HasSubstr("j2,revolute,-3,3,2,0.01,0\r\n"));
  r = cli("delete --robot planar_cli");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("deleted robot"));
  r = cli("delete --robot planar_cli");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("safetymap delete: NOT_FOUND: robot 'planar_cli' does not exist"));
}

// A URDF that is not UTF-8 is refused by the CLI with the byte, before a request is sent (gRPC
// cannot carry such text).
TEST_F(Cli, RegisterRefusesAUrdfThatIsNotUtf8) {
  const std::string path = dir_->file("latin1.urdf");
  std::string text = kPlanarUrdf;
  const std::size_t at = text.find("<link");
  text.insert(at, "<!-- caf\xE9 -->");
  std::ofstream(path) << text;
  const CliRun r = cli("register --urdf " + path + " --name latin1");
  EXPECT_EQ(r.status, 1);
  EXPECT_EQ(r.err, "safetymap register: the URDF is not valid UTF-8 at byte " +
                       std::to_string(at + 8) +
                       " (0xE9): a URDF is read as UTF-8, so save it in that encoding\n");
}

// A URDF stored already under another name is one robot with two names: the new name answers
// with the stored robot's numbers, and `robots` lists it; a directory given for --urdf names the
// flag.
TEST_F(Cli, RegisterUnderAnotherNameAddsTheName) {
  const std::string puma = std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf";
  CliRun r = cli("register --urdf " + puma + " --name cell7");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out,
            "robot 1 'puma560': 6 joints, base -> flange\n"
            "robot 1 'puma560' now also answers to 'cell7': the same URDF, chain and overrides are "
            "one robot, and its maps are shared\n");
  r = cli("register --urdf " + puma + " --name cell7");  // again: the same answer
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("now also answers to 'cell7'"));
  const std::string query = " --q 0.3,0.8,-1.2,0.4,0.9,0.2 --u 1,0,0 --region chest --json";
  const CliRun by_name = cli("query --robot puma560" + query);
  ASSERT_EQ(by_name.status, 0) << by_name.err;
  r = cli("query --robot cell7" + query);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, by_name.out);
  r = cli("robots --robot cell7");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, StartsWith("robot 1 'puma560': 6 joints, base -> flange, "));
  EXPECT_THAT(r.out, HasSubstr(" maps\nalso named 'cell7'\n"));
  r = cli("robots --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("\r\n1,puma560,6,base,flange,"));
  EXPECT_THAT(r.out, HasSubstr(",cell7\r\n2,panda,"));
  r = cli("robots --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("\"other_names\":[\"cell7\"]"));
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 3);  // still one robot per content
  // A name differing only in case from one the robot has is refused, naming it.
  r = cli("register --urdf " + puma + " --name CELL7");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("robot name 'CELL7' differs only in letter case from 'cell7', a "
                               "name of robot 1 'puma560'; names are unique regardless of case"));
  r = cli("register --urdf " + std::string(SAFETYMAP_SOURCE_DIR) + " --name cell7");
  EXPECT_EQ(r.status, 2);
  EXPECT_EQ(r.err, "safetymap register: --urdf: cannot read '" + std::string(SAFETYMAP_SOURCE_DIR) +
                       "': it is a directory\n");
}

// --hold travels to the server, which stores it and returns the loader's warning.
TEST_F(Cli, RegisterHoldsAJointOffThePath) {
  const std::string path = dir_->file("planar_finger.urdf");
  std::ofstream(path) << kPlanarFingerUrdf;
  CliRun r =
      cli("register --urdf " + path + " --name planar_held --tip l2 --hold finger_joint=0.3");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("joints 'finger_joint' = 0.3; links 'finger'"));
  r = cli("robots --robot planar_held --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("\"joint\":\"finger_joint\""));
  EXPECT_THAT(r.out, HasSubstr("\"held_position_rad\":0.3"));
  r = cli("register --urdf " + path + " --name planar_held_bad --tip l2 --hold j2=0.3");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("INVALID_ARGUMENT: held position for joint 'j2': it is on the "
                               "chain from base to tip"));
}

TEST_F(Cli, BuildMapShowsProgressThenMapAndPayload) {
  // The bar on a terminal; in a pipe (below) none.
  CliRun r = run_cli_on_terminal("build-map --robot puma560 --samples 3000 --seed 5 --server " +
                                 server_->address());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("\rbuilding ["));
  EXPECT_THAT(r.err, HasSubstr("100%"));
  r = cli("build-map --robot puma560 --samples 3000 --seed 5");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err, "");  // a stored map: no progress
  EXPECT_THAT(r.out, HasSubstr(": 3000 samples in "));
  EXPECT_THAT(r.out, HasSubstr("(from the store)"));
  r = cli("build-map --robot puma560 --samples 3000 --seed 5 --json --no-progress");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("\"from_cache\":true"));
  EXPECT_EQ(r.err, "");

  r = cli("map --robot puma560 --samples 3000 --seed 5 --cuboid 2 --region hand_fingers");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("hand_fingers_safe_median_mps"));
  EXPECT_THAT(r.out, HasSubstr("\n2       "));
  r = cli("map --robot puma560 --samples 3000 --seed 5 --csv --direction-index 0");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, StartsWith("cuboid,index,direction,samples,mass_min_kg"));
  EXPECT_THAT(r.out, HasSubstr(",+x,"));
  EXPECT_THAT(r.out, Not(HasSubstr(",-x,")));

  r = cli("payload --robot puma560 --samples 3000 --seed 5 " + kPaperPayload +
          " --poi 0,0,0.1 --cuboid 1 --velocities --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out,
              StartsWith("cuboid,direction,point,samples,mass_min_kg,mass_median_kg,mass_max_kg,"
                         "omega_zero_median_mps,omega_free_median_mps,lever_arm_median_mps\r\n"));
  EXPECT_THAT(r.out, HasSubstr("1,+x,tip,"));
  EXPECT_THAT(r.out, HasSubstr("1,-z,poi0,"));
  r = cli("payload --robot puma560 --samples 3000 --seed 5 " + kPaperPayload +
          " --cuboid 1 --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("\"mass_matrix_evaluations\":\"0\""));

  r = cli("map --robot puma560 --samples 3001");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(
      r.err,
      HasSubstr("FAILED_PRECONDITION: robot 'puma560' has no map with these parameters yet"));
  // ... and lists the maps it does have, with how to select one.
  EXPECT_THAT(r.err, HasSubstr(" by id (map_id; CLI: --map ID): map "));
  EXPECT_THAT(r.err, HasSubstr(" (3000 samples, seed 5, cuboid side 0.25 m, 6 directions)"));
}

TEST_F(Cli, RefinedBuildAndItsMapAsTableCsvAndJson) {
  const std::string map_flags =
      "--robot puma560 --samples 1500 --seed 9 --direction 1,0,0 --refine 3,0 --refine-starts 2";
  CliRun r = run_cli_on_terminal("build-map " + map_flags + " --server " + server_->address());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("\rbuilding ["));
  EXPECT_THAT(r.err, HasSubstr("refining ["));
  r = cli("build-map " + map_flags);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr(" 1 directions, refined (from the store)"));
  r = cli("map " + map_flags + " --cuboid 0 --cuboid 1 --region chest --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(
      r.out,
      StartsWith(
          "cuboid,index,direction,samples,mass_min_kg,mass_median_kg,mass_max_kg,"
          "omega_zero_median_mps,omega_free_median_mps,refined,refined_mass_min_kg,"
          "refined_mass_max_kg,refined_omega_zero_max_mps,refined_omega_free_max_mps,"
          "chest_safe_median_mps,chest_binding,chest_fraction_faster,chest_safe_min_mps\r\n"));
  EXPECT_THAT(r.out, HasSubstr("\n0,"));
  EXPECT_THAT(r.out, HasSubstr(",+x,"));
  EXPECT_THAT(r.out, HasSubstr(",yes,"));     // cuboid 0
  EXPECT_THAT(r.out, HasSubstr(",no,,,,,"));  // cuboid 1 is not refined
  r = cli("map " + map_flags + " --cuboid 3");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("refined_mass_max_kg"));
  r = cli("map " + map_flags + " --cuboid 3 --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("\"refine\":{\"enabled\":true,\"cuboids\":[0,3],\"starts\":2}"));
  EXPECT_THAT(r.out, HasSubstr("\"reflected_mass_max_kg\":{\"sampled\":"));

  r = cli("build-map --robot puma560 --refine 1,x");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--refine: '1,x' must be all, off or comma-separated cuboid ids"));
  r = cli("build-map --robot puma560 --refine-starts 3");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--refine-starts needs --refine all or cuboid ids"));
  r = cli("build-map --robot puma560 --refine all --refine-starts 0");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(
      r.err, HasSubstr("--refine-starts: '0' is out of range; it must be an integer from 1 to 64"));
}

// The map id in the JSON that `build-map --json` prints (empty when there is none).
std::string built_map_id(const std::string& json) {
  const std::string key = "\"map_id\":\"";
  const std::size_t at = json.find(key);
  if (at == std::string::npos) return {};
  return json.substr(at + key.size(), json.find('"', at + key.size()) - at - key.size());
}

// `plot` from server data draws exactly what `local plot` draws from the server's database.
TEST_F(Cli, PlotFromServerDataEqualsLocalPlot) {
  CliRun r = cli("build-map --robot puma560 --samples 2500 --seed 13 --json --no-progress");
  ASSERT_EQ(r.status, 0) << r.err;
  const std::string map_id = built_map_id(r.out);
  ASSERT_FALSE(map_id.empty()) << r.out;
  const std::vector<std::string> cases = {
      "--cuboid 4",
      "--cuboid 4 --direction-index 3 " + kPaperPayload +
          " --poi tool=0,0,0.1 --region chest --region hand_fingers",
      "--cuboid 7 --direction-index 1 " + kPaperPayload +
          " --poi 0,0,0.1 --velocities --region chest --contact quasi_static",
      "--cuboid 7 --direction-index 1 " + kPaperPayload +
          " --payload-box 0.02,0,0.08,0.04,0.03,0.06 --payload-contact sternum:0.5"
          " --poi tool=0,0,0.1@palm_dominant:0.25 --velocities --region chest",
  };
  for (std::size_t i = 0; i < cases.size(); ++i) {
    SCOPED_TRACE(cases[i]);
    const std::string remote_svg = dir_->file("remote" + std::to_string(i) + ".svg");
    const std::string local_svg = dir_->file("local" + std::to_string(i) + ".svg");
    const CliRun remote = cli("plot --map " + map_id + " " + cases[i] + " --out " + remote_svg);
    ASSERT_EQ(remote.status, 0) << remote.err;
    EXPECT_THAT(remote.err, HasSubstr("wrote " + remote_svg));
    const CliRun local = run_cli("local plot --db " + dir_->file("cli.db") + " --map " + map_id +
                                 " " + cases[i] + " --out " + local_svg);
    ASSERT_EQ(local.status, 0) << local.err;
    const std::string svg = read_text(remote_svg);
    EXPECT_THAT(svg, StartsWith("<?xml"));
    EXPECT_THAT(svg, HasSubstr("Safety Map, cuboid "));
    if (i > 0) {
      EXPECT_THAT(svg, HasSubstr("payload tip"));
    }
    if (i == 3) {  // the leading point's series and curves marked with the limit that binds
      EXPECT_THAT(svg, HasSubstr(">leading ("));
      EXPECT_THAT(svg, HasSubstr("data-series=\"iso:chest\" data-kind=\"iso-curve\" "
                                 "data-permitted=\"true\" data-binding=\"force\""));
      EXPECT_THAT(svg, HasSubstr("data-series=\"iso:chest:sternum\" data-kind=\"iso-curve\" "
                                 "data-permitted=\"true\" data-binding=\"pressure\""));
      EXPECT_THAT(svg, HasSubstr("data-series=\"iso:hand_fingers:palm_dominant\""));
      EXPECT_THAT(svg, HasSubstr("Chest, sternum 0.5 cm^2: pressure 120 N"));
      EXPECT_THAT(svg, HasSubstr("Chest: force 280 N"));
    }
    EXPECT_EQ(svg, read_text(local_svg));
  }
  // By robot and parameters too.
  r = cli("plot --robot puma560 --samples 2500 --seed 13 --cuboid 4 --out " +
          dir_->file("lookup.svg"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(read_text(dir_->file("lookup.svg")), read_text(dir_->file("remote0.svg")));

  r = cli("plot --map " + map_id + " --out " + dir_->file("x.svg"));
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("flag --cuboid is required"));
  r = cli("plot --map " + map_id + " --cuboid 100000 --out " + dir_->file("x.svg"));
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("INVALID_ARGUMENT: cuboids[0] = 100000 does not exist"));
  r = cli("plot --map " + map_id + " --cuboid 1 --cuboid 2 --out " + dir_->file("x.svg"));
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("flag --cuboid: give one cuboid to plot"));
}

// `payload` and `local payload-map` print the same columns and bytes (one table writer): as a
// table, as CSV and as JSON.
TEST_F(Cli, PayloadEqualsLocalPayloadMap) {
  CliRun r = cli("build-map --robot puma560 --samples 1500 --seed 23 --json --no-progress");
  ASSERT_EQ(r.status, 0) << r.err;
  const std::string map_id = built_map_id(r.out);
  ASSERT_FALSE(map_id.empty()) << r.out;
  const std::string flags = " --map " + map_id + " " + kPaperPayload +
                            " --poi tool=0,0,0.1 --cuboid 1 --velocities --region chest";
  for (const std::string format : {"", " --csv", " --json"}) {
    SCOPED_TRACE(format);
    const CliRun remote = cli("payload" + flags + format);
    ASSERT_EQ(remote.status, 0) << remote.err;
    const CliRun local = run_cli("local payload-map --db " + dir_->file("cli.db") + flags + format);
    ASSERT_EQ(local.status, 0) << local.err;
    EXPECT_EQ(local.out, remote.out);
    EXPECT_EQ(local.err, remote.err);
  }
  r = cli("payload" + flags + " --csv");
  EXPECT_THAT(r.out, StartsWith("cuboid,direction,point,samples,mass_min_kg,mass_median_kg,"
                                "mass_max_kg,omega_zero_median_mps,omega_free_median_mps,"
                                "lever_arm_median_mps,chest_safe_median_mps,chest_binding,"
                                "chest_fraction_faster\r\n"));
  EXPECT_THAT(r.out, HasSubstr("1,+x,tool,"));
}

// `regions` (ListBodyRegions) and `local regions` (core's table) print the same bytes.
TEST_F(Cli, RegionsEqualLocalRegions) {
  for (const std::string format : {"", " --csv", " --json"}) {
    SCOPED_TRACE(format);
    const CliRun remote = cli("regions" + format);
    ASSERT_EQ(remote.status, 0) << remote.err;
    const CliRun local = run_cli("local regions" + format);
    ASSERT_EQ(local.status, 0) << local.err;
    EXPECT_EQ(local.out, remote.out);
  }
  const CliRun csv = cli("regions --csv");
  EXPECT_THAT(
      csv.out,
      StartsWith(
          "region,title,quasi_static_max_force_n,transient_max_force_n,"
          "spring_constant_n_per_mm,effective_mass_kg,locations\r\n"
          "skull_forehead,Skull and forehead,130,none,150,4.4000000000000004,forehead temple\r\n"));
  EXPECT_THAT(csv.out,
              HasSubstr("\r\nhand_fingers,Hands and fingers,140,280,75,0.59999999999999998,"));
  EXPECT_EQ(std::count(csv.out.begin(), csv.out.end(), '\n'), 13);  // the header, 12 regions
}

// `samples` streams from the server exactly what `local samples` writes from its database:
// CSV and JSON byte for byte, in blocks of any size; by id or by robot and parameters.
TEST_F(Cli, SamplesFromTheServerEqualLocalSamples) {
  CliRun r = cli("build-map --robot puma560 --samples 1200 --seed 21 --json --no-progress");
  ASSERT_EQ(r.status, 0) << r.err;
  const std::string map_id = built_map_id(r.out);
  ASSERT_FALSE(map_id.empty()) << r.out;
  const CliRun local = run_cli("local samples --db " + dir_->file("cli.db") + " --map " + map_id);
  ASSERT_EQ(local.status, 0) << local.err;
  EXPECT_EQ(std::count(local.out.begin(), local.out.end(), '\n'), 1 + 1200 * 6);
  // One block (the default), blocks of 7 (the last one short), and a lookup by parameters.
  for (const std::string& how : {"--map " + map_id, "--map " + map_id + " --samples-per-block 7",
                                 std::string("--robot puma560 --samples 1200 --seed 21")}) {
    SCOPED_TRACE(how);
    const CliRun remote = cli("samples " + how);
    ASSERT_EQ(remote.status, 0) << remote.err;
    EXPECT_EQ(remote.out, local.out);
  }
  const CliRun local_json =
      run_cli("local samples --json --db " + dir_->file("cli.db") + " --map " + map_id);
  const std::string file = dir_->file("samples.json");
  r = cli("samples --json --samples-per-block 100 --map " + map_id + " --out " + file);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("wrote 7200 rows (1200 samples x 6 directions) to " + file));
  EXPECT_EQ(read_text(file), local_json.out);
  // Errors name the field; a failed export leaves no file behind.
  r = cli("samples --map " + map_id + " --samples-per-block 70000");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--samples-per-block"));
  r = cli("samples --map 99999 --out " + dir_->file("missing.csv"));
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("NOT_FOUND: map 99999 does not exist"));
  EXPECT_FALSE(std::filesystem::exists(dir_->file("missing.csv")));
  EXPECT_FALSE(std::filesystem::exists(dir_->file("missing.csv.partial")));
  EXPECT_THAT(server_->log(), HasSubstr("method=ExportSamples"));
}

TEST_F(Cli, QueryJsonEqualsLocalQueryJson) {
  const std::string q_file = dir_->file("qs.txt");
  std::ofstream(q_file)
      << "0.3,0.8,-1.2,0.4,0.9,0.2\n# comment\n0,0.5,-0.5,0.1,0.2,0.3\n1,1,-1,1,1,1\n";
  const std::vector<std::string> cases = {
      "--q 0.3,0.8,-1.2,0.4,0.9,0.2 --u 1,0,0",
      "--q 0.3,0.8,-1.2,0.4,0.9,0.2 --u 0,1,0 " + kPaperPayload +
          " --poi 0,0,0.1 --poi 0.02,0,0.05",
      "--q-file " + q_file + " --u 0,0,-1 " + kPaperPayload +
          " --axis 0,0,1 --method rotation_locked",
      "--q-file " + q_file + " --u 1,1,0 --payload-mass 1.5 --method point_mass --poi 0,0,0.2",
      "--q-file " + q_file + " --u 0,1,0 " + kPaperPayload +
          " --payload-box 0.02,0,0.08,0.04,0.03,0.06 --payload-contact sternum:0.5"
          " --poi tool=0,0,0.1@palm_dominant:0.25 --region chest",
      "--q-file " + q_file + " --u 1,0,1 --payload-mass 1 --payload-sphere 0,0,0.1,0.05",
      "--q-file " + q_file +
          " --u 1,0,1 --payload-mass 1 --payload-cylinder 0,0,0.1,0,0,1,0.03,0.05",
      "--q-file " + q_file +
          " --u 0,-1,0 --payload-mass 1 --payload-hull 0,0,0,0.1,0,0.1,0,0.1,0.2",
  };
  for (const std::string& c : cases) {
    const CliRun remote = cli("query --robot puma560 --json " + c);
    const CliRun local = run_cli("local query --robot puma560 --json " + c);
    ASSERT_EQ(remote.status, 0) << remote.err;
    ASSERT_EQ(local.status, 0) << local.err;
    EXPECT_EQ(remote.out, local.out) << c;
    EXPECT_THAT(remote.out, HasSubstr("\"reflected_mass_kg\":"));
  }
  // The human line, and the safe velocities with --region.
  CliRun r = cli(
      "query --robot 1 --q 0.3,0.8,-1.2,0.4,0.9,0.2 --u 1,0,0 --region hand_fingers --region face");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("reflected mass at tip (kg): "));
  EXPECT_THAT(r.out, HasSubstr("tip hand_fingers: safe velocity "));
  EXPECT_THAT(r.out, HasSubstr("tip face: contact not permitted"));
  r = cli("query --robot 1 --q 0.3,0.8,-1.2,0.4,0.9,0.2 --u 1,0,0 --region chest --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(
      r.out,
      HasSubstr(",\"safe_velocity\":[{\"point\":\"tip\",\"region\":\"chest\",\"permitted\":true"));
  // The leading point and the binding limit, for people and as a table.
  const std::string shaped = "query --robot 1 --q 0.3,0.8,-1.2,0.4,0.9,0.2 --u 1,0,0 " +
                             kPaperPayload +
                             " --payload-box 0.02,0,0.08,0.04,0.03,0.06 --payload-contact "
                             "sternum:0.5 --region chest";
  r = cli(shaped);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("leading point of the payload (m, tip axes): 0.06, "));
  EXPECT_THAT(r.out, HasSubstr("leading chest: safe velocity "));
  EXPECT_THAT(r.out, HasSubstr(" m/s (pressure limit, 120 N)"));
  EXPECT_THAT(r.out, HasSubstr("tip chest: safe velocity "));
  EXPECT_THAT(r.out, HasSubstr(" m/s (force limit, 280 N)"));
  EXPECT_THAT(r.err, HasSubstr("payload.shape: its leading point"));
  r = cli(shaped + " --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, StartsWith("index,point,reflected_mass_kg,omega_zero_mps,omega_free_mps,"
                                "chest_safe_velocity_mps,chest_binding,chest_robot_faster\r\n"));
  EXPECT_THAT(r.out, HasSubstr("\r\n0,leading,"));
  EXPECT_THAT(r.out, HasSubstr(",pressure,"));
}

TEST_F(Cli, FailuresExitNonZeroWithTheServersMessage) {
  CliRun r = cli("query --robot puma560 --q 0,0,0,0,0 --u 1,0,0");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err,
              HasSubstr("safetymap query: INVALID_ARGUMENT: configurations[0]: q has 5 values"));
  r = cli("query --robot nobody --q 0,0,0,0,0,0 --u 1,0,0");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("NOT_FOUND: robot 'nobody' does not exist"));
  r = cli("query --robot puma560 --q 0,0,0,0,0,0");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("flag --u is required"));
  r = cli("robots --bogus");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("unknown flag --bogus"));
  r = run_cli("robots --server 127.0.0.1:1 --deadline 2");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("safetymap robots: UNAVAILABLE"));
}

TEST_F(Cli, Health) {
  CliRun r = cli("health");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, "SERVING\n");
  r = cli("health --service safetymap.v1.SafetyMap --json");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, "{\"status\":\"SERVING\"}\n");
  r = cli("health --service nope");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("NOT_FOUND"));
}

}  // namespace
}  // namespace safetymap::testing
