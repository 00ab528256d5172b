// The one --db parser: which backend a value names, how it is shown (passwords as ***), and the
// password file.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <fstream>

#include "backends.hpp"
#include "storage/store_url.hpp"

namespace safetymap::storage {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

TEST(StorageStoreUrl, ChoosesTheBackend) {
  const auto backend = [](std::string_view spec) { return parse_store_location(spec).backend; };
  EXPECT_EQ(backend("safetymap.db"), Backend::kSqlite);
  EXPECT_EQ(backend("/data/maps.db"), Backend::kSqlite);
  EXPECT_EQ(backend(":memory:"), Backend::kSqlite);
  EXPECT_EQ(backend("sqlite:host=odd.db"), Backend::kSqlite);
  EXPECT_EQ(parse_store_location("sqlite:host=odd.db").target, "host=odd.db");
  EXPECT_EQ(backend("postgresql://db.plant/maps"), Backend::kPostgres);
  EXPECT_EQ(backend("postgres://db.plant/maps"), Backend::kPostgres);
  EXPECT_EQ(backend("host=db.plant dbname=maps"), Backend::kPostgres);
  EXPECT_EQ(backend("dbname = maps"), Backend::kPostgres);
  EXPECT_EQ(parse_store_location("host=db dbname=maps").target, "host=db dbname=maps");
}

TEST(StorageStoreUrl, EmptyValuesAreRefusedNamingTheFlag) {
  EXPECT_STORAGE_ERROR(parse_store_location(""), ErrorKind::kInvalidArgument,
                       "--db: must name a database (FILE, sqlite:FILE, postgresql://... or "
                       "host=... dbname=...)");
  EXPECT_STORAGE_ERROR(parse_store_location("sqlite:"), ErrorKind::kInvalidArgument,
                       "--db: 'sqlite:' must be followed by a file name");
}

TEST(StorageStoreUrl, PasswordsAreRedactedWhereverTheyAre) {
  EXPECT_EQ(redact_dsn("postgresql://robot:hunter2@db.plant:5433/maps?sslmode=require"),
            "postgresql://robot:***@db.plant:5433/maps?sslmode=require");
  EXPECT_EQ(redact_dsn("postgres://robot@db/maps?password=hunter2&sslmode=verify-full"),
            "postgres://robot@db/maps?password=***&sslmode=verify-full");
  EXPECT_EQ(redact_dsn("postgresql:///maps?host=/run/pg&PASSWORD=hunter2"),
            "postgresql:///maps?host=/run/pg&PASSWORD=***");
  EXPECT_EQ(redact_dsn("host=db password=hunter2 dbname=maps"), "host=db password=*** dbname=maps");
  EXPECT_EQ(redact_dsn("host=db password = 'hunter 2\\' x' dbname=maps sslmode=require"),
            "host=db password = *** dbname=maps sslmode=require");
  EXPECT_EQ(redact_dsn("host=db dbname=maps"), "host=db dbname=maps");
  EXPECT_EQ(parse_store_location("host=db password=hunter2").display, "host=db password=***");
  EXPECT_EQ(parse_store_location("postgresql://u:hunter2@db/m").display, "postgresql://u:***@db/m");
}

class StoragePasswordFile : public ::testing::Test {
 protected:
  std::string write(const std::string& text, mode_t mode) {
    const std::string path = dir_.file("password");
    std::ofstream(path, std::ios::trunc) << text;
    EXPECT_EQ(chmod(path.c_str(), mode), 0);
    return path;
  }
  test::TempDir dir_;
};

TEST_F(StoragePasswordFile, TheFirstLineIsThePassword) {
  EXPECT_EQ(read_password_file(write("hunter2\n", 0600)), "hunter2");
  EXPECT_EQ(read_password_file(write("hunter2\r\nsecond line\n", 0400)), "hunter2");
  EXPECT_EQ(read_password_file(write(" spaces kept ", 0600)), " spaces kept ");
}

TEST_F(StoragePasswordFile, RefusalsNameTheFileButNeverTheContent) {
  const auto refused = [](const std::string& path) {
    try {
      read_password_file(path);
    } catch (const std::runtime_error& error) {
      return std::string(error.what());
    }
    return std::string("accepted");
  };
  const std::string open = write("hunter2\n", 0644);
  EXPECT_EQ(refused(open), "--db-password-file '" + open +
                               "': mode 0644 lets group or others access it; it holds secrets "
                               "(chmod 600)");
  const std::string empty = write("\nhunter2\n", 0600);
  EXPECT_EQ(refused(empty),
            "--db-password-file '" + empty + "': the first line is empty; it holds the password");
  EXPECT_EQ(refused(dir_.file("missing")),
            "--db-password-file '" + dir_.file("missing") + "': cannot open it");
}

TEST(StorageStoreUrl, SqliteHasNoPasswordAndPostgresNoSizeLimit) {
  test::TempDir dir;
  StoreOptions with_password;
  with_password.password = "hunter2";
  EXPECT_STORAGE_ERROR(open_store(dir.file("a.db"), with_password), ErrorKind::kInvalidArgument,
                       "--db-password-file: the database " + dir.file("a.db") +
                           " is an SQLite file, which has no password");
  StoreOptions limited;
  limited.max_size_bytes = 1 << 20;
  limited.max_size_name = "--db-max-bytes";
  EXPECT_STORAGE_ERROR(open_store("host=/nowhere dbname=x password=hunter2", limited),
                       ErrorKind::kInvalidArgument,
                       "--db-max-bytes: a size limit applies to SQLite files only, not to the "
                       "PostgreSQL database host=/nowhere dbname=x password=***");
}

// The password from a file reaches libpq as its password keyword: a login that requires it
// succeeds with it and fails without it or with a wrong one, and the failure does not show it.
TEST(StorageStoreUrl, PasswordReachesPostgresApartFromTheDsn) {
  test::PostgresServer& server = test::shared_postgres();
  const std::string database = server.create_database();
  server.execute(database, "CREATE ROLE plant LOGIN PASSWORD 'hunter2-secret'");
  server.execute(database, "GRANT ALL ON DATABASE " + database + " TO plant");
  server.execute(database, "GRANT ALL ON SCHEMA public TO plant");
  // The test cluster trusts every local login; this role must give its password.
  server.require_password_for("plant");
  const std::string dsn =
      "host=" + server.socket_dir() + " port=5432 dbname=" + database + " user=plant";
  try {
    open_store(dsn, {});
    ADD_FAILURE() << "logged in without a password";
  } catch (const StorageError& error) {
    EXPECT_EQ(error.kind(), ErrorKind::kIo);
    EXPECT_THAT(error.what(), HasSubstr("dbname " + database));
  }
  StoreOptions options;
  options.password = "wrong-password";
  try {
    open_store(dsn, options);
    ADD_FAILURE() << "logged in with a wrong password";
  } catch (const StorageError& error) {
    EXPECT_THAT(error.what(), HasSubstr("password authentication failed for user \"plant\""));
    EXPECT_THAT(error.what(), Not(HasSubstr("wrong-password")));
  }
  options.password = "hunter2-secret";
  const OpenedStore opened = open_store(dsn, options);
  EXPECT_EQ(opened.store->put_robot(test::make_robot("arm")).name, "arm");

  // libpq's own sources work as well: PGPASSWORD, and a PGPASSFILE (mode 0600).
  setenv("PGPASSWORD", "hunter2-secret", 1);
  EXPECT_EQ(open_store(dsn, {}).store->list_robots().size(), 1u);
  unsetenv("PGPASSWORD");
  test::TempDir dir;
  const std::string passfile = dir.file("pgpass");
  std::ofstream(passfile) << "*:*:*:plant:hunter2-secret\n";
  ASSERT_EQ(chmod(passfile.c_str(), 0600), 0);
  setenv("PGPASSFILE", passfile.c_str(), 1);
  EXPECT_EQ(open_store(dsn, {}).store->list_robots().size(), 1u);
  unsetenv("PGPASSFILE");
}

}  // namespace
}  // namespace safetymap::storage
