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

TEST_F(CliPostgres, UnreachableDatabaseIsNamedWithoutItsPassword) {
  const std::string nowhere = postgres_.socket_dir() + "/nowhere";
  const CliRun r = run_cli("local samples --map 1 --db 'host=" + nowhere +
                           " port=5999 dbname=plant password=hunter2'");
  EXPECT_NE(r.status, 0);
  EXPECT_THAT(
      r.err, HasSubstr("cannot connect to PostgreSQL host " + nowhere + " port 5999 dbname plant"));
  EXPECT_THAT(r.err, Not(HasSubstr("hunter2")));
}

}  // namespace
