// Crash safety: a child process is SIGKILLed in the middle of put_map's transaction, after the
// k-th blob insert, on every backend. The database must reopen healthy, without any trace of the
// partial map.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>

#include "backends.hpp"

namespace safetymap::storage {
namespace {

using test::BackendKind;
using test::blobs_of_kind;
using test::make_map;
using test::make_robot;
using ::testing::ElementsAreArray;

// Forks a child that opens the store and calls put_map(map), killing itself with SIGKILL right
// after blob number kill_after (0: never). Returns the child's wait status. The parent must have
// no store open: connections do not survive fork().
int put_map_in_child(const test::BackendDatabase& db, const NewMap& map, std::size_t kill_after) {
  const pid_t pid = fork();
  if (pid == 0) {
    int code = 0;
    try {
      StoreOptions options;
      options.test_after_blob_insert = [kill_after](std::size_t inserted) {
        if (inserted == kill_after) std::raise(SIGKILL);
      };
      db.open(options)->put_map(map);
    } catch (...) {
      code = 2;
    }
    _exit(code);  // no exit handlers or gtest teardown in the child
  }
  int status = 0;
  EXPECT_EQ(waitpid(pid, &status, 0), pid);
  return status;
}

class StorageCrashMidWrite : public ::testing::TestWithParam<std::tuple<BackendKind, std::size_t>> {
 protected:
  void SetUp() override {
    const auto store = db_->open();
    robot_ = store->put_robot(make_robot("arm"));
    for (std::uint64_t seed = 1; seed <= 2; ++seed) {
      earlier_maps_.push_back(
          make_map(robot_.id, "earlier-" + std::to_string(seed), 2, 200000, seed));
      earlier_.push_back(store->put_map(earlier_maps_.back()));
    }
  }

  const BackendKind kind_ = std::get<0>(GetParam());
  const std::unique_ptr<test::BackendDatabase> db_ = test::make_database(kind_);
  RobotRecord robot_;
  std::vector<NewMap> earlier_maps_;
  std::vector<MapRecord> earlier_;
  // Six blobs (five 1 MiB "samples" and a "summary"): more than SQLite's page cache, so the
  // transaction spills uncommitted pages into the WAL before the kill (PostgreSQL, too, has
  // written them to its WAL and table files).
  const NewMap map_ = make_map(1, "crashing", 5, 1 << 20, 7);
};

TEST_P(StorageCrashMidWrite, LeavesNoPartialMapAndTheSamePutSucceedsAfterwards) {
  const std::size_t kill_after = std::get<1>(GetParam());
  const int status = put_map_in_child(*db_, map_, kill_after);
  ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) << "wait status " << status;
  if (kind_ == BackendKind::kSqlite) {
    const std::string path = db_->spec();
    if (kill_after >= 3) {
      // Evidence that the crash happened with uncommitted data already in the WAL file.
      EXPECT_GT(std::filesystem::file_size(path + "-wal"), 1u << 20);
    }
    // An independent connection recovers the WAL and finds a healthy file.
    Database db = test::raw_connection(path);
    EXPECT_EQ(db.query_text("PRAGMA integrity_check", "check"), "ok");
  }
  EXPECT_EQ(db_->query_int("SELECT count(*) FROM maps"), 2);
  EXPECT_EQ(db_->query_int("SELECT count(*) FROM map_blobs WHERE map_id NOT IN "
                           "(SELECT id FROM maps)"),
            0);
  EXPECT_EQ(db_->query_int("SELECT count(*) FROM map_blobs"), 2 * 3);

  const auto opened = db_->open();
  Store& store = *opened;
  EXPECT_EQ(store.find_map(robot_.id, "crashing"), std::nullopt);
  EXPECT_THAT(store.list_maps(std::nullopt), ElementsAreArray(earlier_));
  for (std::size_t i = 0; i < earlier_.size(); ++i) {
    EXPECT_EQ(store.get_map(earlier_[i].id)->checksum, map_checksum(earlier_maps_[i].blobs));
    EXPECT_NO_THROW(store.verify_map(earlier_[i].id));
    EXPECT_EQ(store.read_blobs(earlier_[i].id, "samples"),
              blobs_of_kind(earlier_maps_[i], "samples"));
  }

  const MapRecord record = store.put_map(map_);
  EXPECT_EQ(record.checksum, map_checksum(map_.blobs));
  EXPECT_EQ(store.read_blobs(record.id, "samples"), blobs_of_kind(map_, "samples"));
  EXPECT_EQ(store.read_blobs(record.id, "summary"), blobs_of_kind(map_, "summary"));
}

// After the first blob, in the middle, and after the last blob just before COMMIT.
INSTANTIATE_TEST_SUITE_P(StorageKillAfterBlob, StorageCrashMidWrite,
                         ::testing::Combine(::testing::Values(BackendKind::kSqlite,
                                                              BackendKind::kPostgres),
                                            ::testing::Values(1, 3, 5, 6)),
                         [](const auto& info) {
                           return test::backend_name({std::get<0>(info.param), info.index}) + "_k" +
                                  std::to_string(std::get<1>(info.param));
                         });

// Control: the same child without a kill stores the map, so the kills above are what prevents it.
class StorageCrashControl : public test::BackendTest {};
SAFETYMAP_ON_EVERY_BACKEND(StorageCrashControl);

TEST_P(StorageCrashControl, ChildWithoutKillStoresTheMap) {
  const NewMap map = make_map(1, "p", 2, 1000, 1);
  db_->open()->put_robot(make_robot("arm"));
  const int status = put_map_in_child(*db_, map, 0);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "wait status " << status;
  const auto store = db_->open();
  const std::optional<MapRecord> record = store->find_map(1, "p");
  ASSERT_TRUE(record.has_value());
  EXPECT_EQ(store->read_blobs(record->id, "samples"), blobs_of_kind(map, "samples"));
}

}  // namespace
}  // namespace safetymap::storage
