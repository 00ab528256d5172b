// safetymap local build-map / payload-map / plot against a real SQLite file.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "tests/support/cli_run.hpp"

namespace {

using ::testing::HasSubstr;

using safetymap::testing::CliRun;

CliRun run(const std::string& args) {
  return safetymap::testing::run_cli(args);
}

class CliMap : public ::testing::Test {
 protected:
  void SetUp() override {
    db_ = ::testing::TempDir() + "cli_map_" + std::to_string(getpid()) + ".db";
    for (const char* s : {"", "-wal", "-shm"}) std::filesystem::remove(db_ + s);
  }
  std::string db_;
};

const std::string kPayload =
    " --payload-mass 2 --payload-com 0.05,0.01,0.015 --payload-inertia 0.2,0.3,0.4,0,0,0";

// The human table: every header in full (with its unit), each column as wide as its widest
// cell, two spaces apart; --csv: CRLF records (the remote commands' CSV too, server_cli_test).
TEST_F(CliMap, TableHeadersAreNeverCutOff) {
  const std::string base = "local build-map --robot puma560 --db " + db_ + " --samples 300";
  CliRun r = run(base);
  ASSERT_EQ(r.status, 0) << r.err;
  const std::string header =
      "cuboid_id  ix  iy  iz  direction_index  count  reflected_mass_kg_median  "
      "omega_zero_mps_median  omega_free_mps_median\n";
  EXPECT_EQ(r.out.substr(0, r.out.find('\n') + 1), header);
  std::istringstream lines(r.out);
  std::string line;
  while (std::getline(lines, line)) {
    EXPECT_LE(line.size(), header.size() + 16) << line;  // cells fit under their header
    EXPECT_NE(line.back(), ' ') << line;
  }
  r = run(base + " --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out.substr(0, 10), "cuboid_id,");
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'),
            std::count(r.out.begin(), r.out.end(), '\r'));
}

// The progress bar: on a terminal only (a pseudo-terminal from util-linux `script`), never as
// carriage-return frames in a pipe or log, and not for a map that is already stored.
TEST_F(CliMap, ProgressBarDrawsOnlyOnATerminalAndOnlyForABuild) {
  const std::string build = "local build-map --robot puma560 --samples 4000 --db " + db_;
  CliRun r = safetymap::testing::run_cli_on_terminal(build);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("\rbuilding ["));
  EXPECT_THAT(r.err, HasSubstr("100%"));
  EXPECT_THAT(r.err, HasSubstr("(built and stored)"));
  r = safetymap::testing::run_cli_on_terminal(build);
  EXPECT_THAT(r.err, HasSubstr("(already stored)"));
  EXPECT_THAT(r.err, ::testing::Not(HasSubstr("building [")));
  // Into a pipe, as in a log: no frames at all, only the summary line.
  std::filesystem::remove(db_);
  r = run(build);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err.find('\r'), std::string::npos) << r.err;
  EXPECT_THAT(r.err, HasSubstr("(built and stored)"));
  // --no-progress on a terminal: no bar either.
  std::filesystem::remove(db_);
  r = safetymap::testing::run_cli_on_terminal(build + " --no-progress");
  EXPECT_THAT(r.err, HasSubstr("(built and stored)"));
  EXPECT_THAT(r.err, ::testing::Not(HasSubstr("building [")));
}

// Every sample of a stored map, as CSV and JSON; one row checked against `local query` at the
// same configuration and direction (an independent path through the engine): the map stores
// the same reflected mass and velocities, to 1e-12 relative.
TEST_F(CliMap, SamplesExportEveryRowAndAgreeWithAQuery) {
  CliRun r = run("local build-map --robot puma560 --samples 200 --db " + db_);
  ASSERT_EQ(r.status, 0) << r.err;
  r = run("local samples --db " + db_ + " --map 1");
  ASSERT_EQ(r.status, 0) << r.err;
  std::istringstream lines(r.out);
  std::string header, row;
  std::getline(lines, header);
  EXPECT_EQ(header,
            "sample,cuboid_id,q0_rad,q1_rad,q2_rad,q3_rad,q4_rad,q5_rad,tip_x_m,tip_y_m,tip_z_m,"
            "direction_index,direction_x,direction_y,direction_z,reflected_mass_kg,"
            "omega_zero_mps,omega_free_mps\r");
  std::vector<std::string> rows;
  while (std::getline(lines, row)) rows.push_back(row);
  ASSERT_EQ(rows.size(), 200u * 6u);  // every sample x every direction
  // Row 7 * 6 + 3: sample 7, direction 3 (-y).
  std::vector<std::string> cells;
  {
    std::istringstream fields(rows[7 * 6 + 3]);
    std::string cell;
    while (std::getline(fields, cell, ',')) cells.push_back(cell);
  }
  ASSERT_EQ(cells.size(), 18u);
  EXPECT_EQ(cells[0], "7");
  EXPECT_EQ(cells[11], "3");
  const std::string q =
      cells[2] + "," + cells[3] + "," + cells[4] + "," + cells[5] + "," + cells[6] + "," + cells[7];
  const std::string u = cells[12] + "," + cells[13] + "," + cells[14];
  CliRun query = run("local query --robot puma560 --json --q " + q + " --u " + u);
  ASSERT_EQ(query.status, 0) << query.err;
  const auto number_after = [&](const std::string& key) {
    const std::size_t at = query.out.find("\"" + key + "\":");
    EXPECT_NE(at, std::string::npos) << key;
    return std::stod(query.out.substr(at + key.size() + 3));
  };
  const double mass = std::stod(cells[15]), omega_zero = std::stod(cells[16]),
               omega_free = std::stod(cells[17]);
  EXPECT_NEAR(mass, number_after("reflected_mass_kg"), 1e-12 * mass);
  EXPECT_NEAR(omega_zero, number_after("omega_zero"), 1e-12 * omega_zero);
  EXPECT_NEAR(omega_free, number_after("omega_free"), 1e-12 * omega_free);
  // JSON, into a file.
  const std::string path = db_ + ".samples.json";
  r = run("local samples --db " + db_ + " --map 1 --json --out " + path);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("wrote 1200 rows (200 samples x 6 directions) to " + path));
  std::ifstream in(path);
  const std::string json((std::istreambuf_iterator<char>(in)), {});
  EXPECT_THAT(json, ::testing::StartsWith("{\"table\":\"samples\",\n\"columns\":[\"sample\","));
  EXPECT_EQ(std::count(json.begin(), json.end(), '\n'),
            1200 + 4);  // rows, 3 framing lines, the end
  std::filesystem::remove(path);
  r = run("local samples --db " + db_ + " --map 9");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("map 9"));
}

// Integer flags: one strict parser; a 64-bit seed is taken exactly (no double on the way).
TEST_F(CliMap, IntegerFlagsAreStrictAndSeedsKeepAll64Bits) {
  const std::string base = "local build-map --robot puma560 --db " + db_ + " --samples 200 ";
  CliRun r = run(base + "--seed 18446744073709551615 --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  r = run(base + "--seed 18446744073709551614 --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("map 2 of robot"));  // a different seed: a different map
  r = run(base + "--seed 18446744073709551615 --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("map 1 of robot 'puma560'"));
  EXPECT_THAT(r.err, HasSubstr("(already stored)"));
  for (const auto& [flags, message] : std::vector<std::pair<std::string, std::string>>{
           {"--seed -1",
            "--seed: '-1' is out of range; it must be an integer from 0 to 18446744073709551615"},
           {"--seed 18446744073709551616",
            "--seed: '18446744073709551616' is out of range; it must be an integer from 0 to "
            "18446744073709551615"},
           {"--threads 1e3",
            "--threads: '1e3' is not an integer; it must be an integer from 0 to 2147483647"},
           {"--threads 2.0",
            "--threads: '2.0' is not an integer; it must be an integer from 0 to 2147483647"},
       }) {
    r = run(base + flags);
    EXPECT_EQ(r.status, 2) << flags;
    EXPECT_THAT(r.err, HasSubstr(message)) << flags;
  }
}

// One spelling for the local and the remote CLI (--cuboid-side, --bounds-min/--bounds-max); the
// old local spelling (--side, --bounds) is an alias that names the same map.
TEST_F(CliMap, MapFlagsShareTheRemoteSpellingAndKeepTheOldAlias) {
  const std::string base = "local build-map --robot puma560 --db " + db_ + " --samples 800 ";
  CliRun r = run(base + "--cuboid-side 0.3 --bounds-min -1,-1,-0.5 --bounds-max 1,1,1.5 --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("map 1 of robot 'puma560'"));
  EXPECT_THAT(r.err, HasSubstr("(built and stored)"));
  r = run(base + "--side 0.3 --bounds -1,-1,-0.5,1,1,1.5 --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("map 1 of robot 'puma560'"));
  EXPECT_THAT(r.err, HasSubstr("(already stored)"));
  r = run(base + "--side 0.2");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("map 2 of robot 'puma560'"));

  r = run(base + "--side 0.3 --cuboid-side 0.3");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("give one of --cuboid-side and its alias --side"));
  r = run(base + "--bounds -1,-1,-1,1,1,1 --bounds-min -1,-1,-1 --bounds-max 1,1,1");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err,
              HasSubstr("give --bounds-min with --bounds-max, or their alias --bounds, not both"));
  r = run(base + "--bounds-min -1,-1,-1");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("give --bounds-min and --bounds-max together"));
}

TEST_F(CliMap, RefinedBuildAddsRefinedColumnsAndIsItsOwnMap) {
  const std::string base =
      "local build-map --robot puma560 --db " + db_ + " --samples 800 --direction 0,0,1 ";
  CliRun r = run(base + "--refine 2 --refine-starts 1 --region chest --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("map 1 of robot 'puma560': 800 samples in "));
  EXPECT_THAT(r.err, HasSubstr(" cuboids, 1 cells refined (built and stored)"));
  EXPECT_THAT(r.out, HasSubstr(",omega_free_mps_max,refined,reflected_mass_kg_refined_min,"
                               "reflected_mass_kg_refined_max,omega_zero_mps_refined_max,"
                               "omega_free_mps_refined_max,chest_permitted,"));
  EXPECT_THAT(r.out, HasSubstr("\r\n2,"));
  r = run(base + "--csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("map 2 of robot 'puma560'"));  // unrefined: another map
  EXPECT_THAT(r.out, ::testing::Not(HasSubstr("refined")));
  r = run(base + "--refine none");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--refine: 'none' must be all, off or comma-separated cuboid ids"));
}

TEST_F(CliMap, BuildOnceThenFromTheStoreAndApplyAPayload) {
  CliRun r = run("local build-map --robot puma560 --db " + db_ + " --samples 3000 --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("map 1 of robot 'puma560': 3000 samples in"));
  EXPECT_THAT(r.err, HasSubstr("(built and stored)"));
  const auto lines = std::count(r.out.begin(), r.out.end(), '\n');
  EXPECT_GT(lines, 6);
  EXPECT_EQ((lines - 1) % 6, 0);  // one row per cuboid and direction, plus the header
  const std::string first = r.out;

  r = run("local build-map --robot puma560 --db " + db_ + " --samples 3000 --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("map 1 of robot 'puma560'"));
  EXPECT_THAT(r.err, HasSubstr("(already stored)"));
  EXPECT_EQ(r.out, first);  // the stored map gives the same summaries

  r = run("local payload-map --db " + db_ + " --map 1" + kPayload +
          " --poi tool=0,0,0.1 --velocities --region chest --csv");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("chest_fraction_faster"));
  EXPECT_THAT(r.out, HasSubstr(",tool,"));
  // Two points (tip, tool) per cuboid and direction.
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n') - 1, 2 * (lines - 1));

  r = run("local payload-map --db " + db_ + " --map 1" + kPayload +
          " --cuboid 0 --direction-index 2 --json");
  ASSERT_EQ(r.status, 0) << r.err;
  // The UpdatePayload reply as `payload --json` prints it (one line).
  EXPECT_THAT(r.out, HasSubstr("\"mass_matrix_evaluations\":\"0\""));
  EXPECT_THAT(r.out, HasSubstr("\"cuboid_id\":0"));
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1);
}

TEST_F(CliMap, PlotsWellFormedSvg) {
  ASSERT_EQ(run("local build-map --robot puma560 --db " + db_ + " --samples 2000").status, 0);
  const std::string svg = ::testing::TempDir() + "cli_map.svg";
  CliRun r = run("local plot --db " + db_ + " --map 1 --cuboid 3 --direction-index 0" + kPayload +
                 " --poi tool=0,0,0.1 --velocities --region chest --out " + svg);
  ASSERT_EQ(r.status, 0) << r.err;
  std::ifstream file(svg);
  const std::string text((std::istreambuf_iterator<char>(file)), {});
  EXPECT_THAT(text, HasSubstr("data-series=\"payload-free tip\""));
  EXPECT_THAT(text, HasSubstr("data-series=\"payload tip\""));
  EXPECT_THAT(text, HasSubstr("data-series=\"tool\""));
  EXPECT_EQ(std::system(("xmllint --noout " + svg).c_str()), 0);

  const std::string grid = ::testing::TempDir() + "cli_grid.svg";
  r = run("local plot --db " + db_ + " --map 1 --grid --figure allowed_velocity" + kPayload +
          " --region chest --out " + grid);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(std::system(("xmllint --noout " + grid).c_str()), 0);
}

TEST_F(CliMap, ErrorsNameTheInput) {
  CliRun r = run("local build-map --robot puma560 --db " + db_ + " --samples 0");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("samples = 0 must be between 1 and the limit max_samples"));
  r = run("local build-map --robot puma560 --db " + db_ + " --samples 10 --direction 0,0,0");
  EXPECT_THAT(r.err, HasSubstr("directions[0] = (0, 0, 0) must be a finite non-zero vector"));
  r = run("local payload-map --db " + db_ + " --map 42" + kPayload);
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("map 42 does not exist"));
  r = run("local payload-map --db " + db_ + " --map 1");
  EXPECT_THAT(r.err, HasSubstr("flag --payload-mass is required"));
  ASSERT_EQ(run("local build-map --robot puma560 --db " + db_ + " --samples 500").status, 0);
  r = run("local payload-map --db " + db_ + " --map 1" + kPayload + " --cuboid 99999");
  EXPECT_THAT(r.err, HasSubstr("cuboid 99999 does not exist"));
  r = run("local payload-map --db " + db_ + " --map 1 --payload-mass 2 --region elbowz");
  EXPECT_THAT(r.err, HasSubstr("elbowz"));
  r = run("local payload-map --db " + db_ + " --map 1 --payload-mass 2 --contact soft");
  EXPECT_THAT(r.err, HasSubstr("--contact: 'soft' must be transient or quasi_static"));
}

}  // namespace
