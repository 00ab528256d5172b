// safetymap local commands on a PostgreSQL database (--db postgresql://... or a keyword DSN,
// --db-password-file), against the test binary's private cluster: the map one command builds,
// the next finds, and SQLite and PostgreSQL give the same table.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <fstream>
#include <string>

#include "tests/support/cli_run.hpp"
#include "tests/support/postgres_server.hpp"

namespace {

using safetymap::testing::CliRun;
using safetymap::testing::run_cli;
using ::testing::HasSubstr;
using ::testing::Not;

class CliPostgres : public ::testing::Test {
 protected:
  safetymap::test::PostgresServer& postgres_ = safetymap::test::shared_postgres();
  const std::string database_ = postgres_.create_database();
  const std::string dir_ = ::testing::TempDir();
};

TEST_F(CliPostgres, BuildMapThenSamplesFromTheDatabase) {
  const std::string uri = postgres_.uri(database_);
  const std::string build =
      "local build-map --robot puma560 --samples 300 --csv --db '" + uri + "'";
  const CliRun built = run_cli(build);
  ASSERT_EQ(built.status, 0) << built.err;
  EXPECT_EQ(postgres_.query_int(database_, "SELECT count(*) FROM maps"), 1);

  // The same table from an SQLite file: the backend changes nothing in the numbers.
  const std::string file = dir_ + "cli_postgres_" + std::to_string(getpid()) + ".db";
  const CliRun on_sqlite =
      run_cli("local build-map --robot puma560 --samples 300 --csv --db " + file);
  ASSERT_EQ(on_sqlite.status, 0) << on_sqlite.err;
  EXPECT_EQ(built.out, on_sqlite.out);
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((file + suffix).c_str());

  // A keyword DSN with a password file (the cluster trusts local logins: the password is sent
  // and not needed); the map is found, not built again.
  const std::string password_file = dir_ + "cli_pg_password_" + std::to_string(getpid());
  std::ofstream(password_file) << "hunter2\n";
  ASSERT_EQ(chmod(password_file.c_str(), 0600), 0);
  const std::string dsn = postgres_.dsn(database_);
  const CliRun samples =
      run_cli("local samples --map 1 --db '" + dsn + "' --db-password-file " + password_file);
  ASSERT_EQ(samples.status, 0) << samples.err;
  EXPECT_THAT(samples.out.substr(0, samples.out.find('\n')), HasSubstr("sample"));
  EXPECT_EQ(postgres_.query_int(database_, "SELECT count(*) FROM maps"), 1);
  std::remove(password_file.c_str());
}

// One content under several names on PostgreSQL as on SQLite: `migrate` copies the other
// names, a name added on either answers with the robot's maps, and names stay unique regardless
// of case across first and other names.
TEST_F(CliPostgres, OtherNamesAreCopiedAndAddedAsOnSqlite) {
  const std::string file = dir_ + "cli_pg_names_" + std::to_string(getpid()) + ".db";
  const std::string build = "local build-map --robot puma560 --samples 200 --no-progress --db ";
  const std::string note =
      "robot 1 'cell7' now also answers to 'cell8': the same URDF, chain and overrides are one "
      "robot, and its maps are shared\n";
  CliRun r = run_cli(build + file + " --name cell7");
  ASSERT_EQ(r.status, 0) << r.err;
  r = run_cli(build + file + " --name cell8");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr(note));
  EXPECT_THAT(r.err, HasSubstr("\nmap 1 of robot 'cell7': 200 samples"));

  const std::string uri = postgres_.uri(database_);
  r = run_cli("migrate --from " + file + " --to '" + uri + "'");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("robot 'cell7': copied (id 1), also named 'cell8'\n"));
  EXPECT_EQ(postgres_.query_int(database_, "SELECT count(*) FROM robot_names"), 1);
  r = run_cli(build + "'" + uri + "' --name cell8");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr(note));
  EXPECT_THAT(r.err, HasSubstr("\nmap 1 of robot 'cell7': 200 samples"));
  EXPECT_THAT(r.err, HasSubstr("(already stored)"));
  r = run_cli(build + "'" + uri + "' --name cell9");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.err, HasSubstr("robot 1 'cell7' now also answers to 'cell9'"));
  EXPECT_EQ(postgres_.query_int(database_, "SELECT count(*) FROM robot_names"), 2);
  EXPECT_EQ(postgres_.query_int(database_, "SELECT count(*) FROM maps"), 1);

  for (const std::string& db : {file, "'" + uri + "'"}) {
    r = run_cli("local build-map --robot ur5e --samples 200 --no-progress --name CELL8 --db " + db);
    EXPECT_EQ(r.status, 1);
    EXPECT_THAT(r.err, HasSubstr("robot name 'CELL8' differs only in letter case from 'cell8', a "
                                 "name of robot 1 'cell7'; names are unique regardless of case"));
  }
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((file + suffix).c_str());
}

TEST_F(CliPostgres, UnreachableDatabaseIsNamedWithoutItsPassword) {
  const std::string nowhere = postgres_.socket_dir() + "/nowhere";
  const CliRun r = run_cli("local samples --map 1 --db 'host=" + nowhere +
                           " port=5999 dbname=plant password=hunter2'");
  EXPECT_NE(r.status, 0);
  EXPECT_THAT(
      r.err, HasSubstr("cannot connect to PostgreSQL host " + nowhere + " port 5999 dbname plant"));
  EXPECT_THAT(r.err, Not(HasSubstr("hunter2")));
}

// `safetymap migrate`: an SQLite file's robots and maps into PostgreSQL, every checksum verified;
// run twice, the second copies nothing; the maps then answer the same from either database.
TEST_F(CliPostgres, MigrateCopiesEveryMapOnceAndVerifiesItsChecksum) {
  const std::string file = dir_ + "cli_migrate_" + std::to_string(getpid()) + ".db";
  for (const char* build :
       {"--samples 300", "--samples 400 --seed 3", "--samples 200 --refine all"}) {
    const CliRun r =
        run_cli("local build-map --robot puma560 --csv --db " + file + " " + std::string(build));
    ASSERT_EQ(r.status, 0) << r.err;
  }
  const CliRun r = run_cli("local build-map --robot ur5e --samples 200 --csv --db " + file);
  ASSERT_EQ(r.status, 0) << r.err;
  const std::string uri = postgres_.uri(database_);

  const CliRun first = run_cli("migrate --from " + file + " --to '" + uri + "'");
  ASSERT_EQ(first.status, 0) << first.err;
  EXPECT_THAT(first.out, HasSubstr("maps: 4 copied, 0 present; every map's checksum verified"));
  EXPECT_THAT(first.err, HasSubstr("robot 'puma560': copied"));
  EXPECT_THAT(first.err, HasSubstr("checksum verified"));
  EXPECT_EQ(postgres_.query_int(database_, "SELECT count(*) FROM maps"), 4);
  const CliRun second = run_cli("migrate --from " + file + " --to '" + uri + "'");
  ASSERT_EQ(second.status, 0) << second.err;
  EXPECT_THAT(second.out, HasSubstr("maps: 0 copied, 4 present; every map's checksum verified"));
  EXPECT_EQ(postgres_.query_int(database_, "SELECT count(*) FROM maps"), 4);

  // The same samples from both databases, byte for byte (the refined map too).
  for (const char* map : {"1", "3"}) {
    const CliRun a = run_cli("local samples --map " + std::string(map) + " --db " + file);
    const CliRun b = run_cli("local samples --map " + std::string(map) + " --db '" + uri + "'");
    ASSERT_EQ(a.status, 0) << a.err;
    ASSERT_EQ(b.status, 0) << b.err;
    EXPECT_EQ(a.out, b.out);
  }
  const CliRun refined_a =
      run_cli("local build-map --robot puma560 --samples 200 --refine all --csv --db " + file);
  const CliRun refined_b = run_cli(
      "local build-map --robot puma560 --samples 200 --refine all --csv --db '" + uri + "'");
  ASSERT_EQ(refined_b.status, 0) << refined_b.err;
  EXPECT_EQ(refined_a.out, refined_b.out);  // found, not built: the refined extremes came along
  EXPECT_EQ(postgres_.query_int(database_, "SELECT count(*) FROM maps"), 4);

  const CliRun missing = run_cli("migrate --from " + dir_ + "no_such.db --to '" + uri + "'");
  EXPECT_EQ(missing.status, 1);
  EXPECT_THAT(missing.err, HasSubstr("no_such.db"));
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((file + suffix).c_str());
}

}  // namespace
