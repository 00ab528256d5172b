// Robots: put/get/find, content deduplication, name clashes and cascading deletes, on every
// backend.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "backends.hpp"

namespace safetymap::storage {
namespace {

using test::make_map;
using test::make_robot;
using ::testing::ElementsAre;
using ::testing::Field;

class StorageRobots : public test::BackendTest {};
SAFETYMAP_ON_EVERY_BACKEND(StorageRobots);

TEST_P(StorageRobots, PutThenGetAndFind) {
  const auto opened = db_->open();
  Store& store = *opened;
  const NewRobot robot = make_robot("ur5");
  const RobotRecord record = store.put_robot(robot);
  EXPECT_GT(record.id, 0);
  EXPECT_EQ(record.name, "ur5");
  EXPECT_EQ(record.urdf, robot.urdf);
  EXPECT_EQ(record.base_link, "base");
  EXPECT_EQ(record.tip_link, "tool0");
  EXPECT_EQ(record.overrides_json, robot.overrides_json);
  EXPECT_EQ(record.content_hash, robot_content_hash(robot));
  EXPECT_EQ(record.content_hash.size(), 64u);
  EXPECT_GT(record.created_unix_ms, 0);

  EXPECT_EQ(store.get_robot(record.id), record);
  EXPECT_EQ(store.find_robot_by_name("ur5"), record);
  EXPECT_EQ(store.find_robot_by_hash(record.content_hash), record);
  EXPECT_EQ(store.get_robot(record.id + 1), std::nullopt);
  EXPECT_EQ(store.find_robot_by_name("kuka"), std::nullopt);
  EXPECT_EQ(store.find_robot_by_hash("00"), std::nullopt);
}

TEST(StorageRobotHash, ContentHashCoversContentButNotTheName) {
  const NewRobot robot = make_robot("a");
  NewRobot renamed = robot;
  renamed.name = "b";
  EXPECT_EQ(robot_content_hash(robot), robot_content_hash(renamed));
  for (std::string NewRobot::*field :
       {&NewRobot::urdf, &NewRobot::base_link, &NewRobot::tip_link, &NewRobot::overrides_json}) {
    NewRobot changed = robot;
    changed.*field += " ";
    EXPECT_NE(robot_content_hash(changed), robot_content_hash(robot));
  }
  // Length prefixes: moving a character from one field to the next changes the hash.
  NewRobot shifted = robot;
  shifted.base_link = "bas";
  shifted.tip_link = "e" + robot.tip_link;
  EXPECT_NE(robot_content_hash(shifted), robot_content_hash(robot));
}

TEST_P(StorageRobots, SameContentIsTheSameRobot) {
  const auto opened = db_->open();
  Store& store = *opened;
  const RobotRecord first = store.put_robot(make_robot("ur5"));
  EXPECT_EQ(store.put_robot(make_robot("ur5")), first);
  // A different name with the same content is added to the robot, which keeps its first name.
  RobotRecord named = first;
  named.other_names = {"ur5-copy"};
  EXPECT_EQ(store.put_robot(make_robot("ur5-copy")), named);
  EXPECT_EQ(store.put_robot(make_robot("ur5-copy")), named);  // idempotent
  named.other_names = {"cell 2", "ur5-copy"};                 // byte-wise sorted
  EXPECT_EQ(store.put_robot(make_robot("cell 2")), named);
  EXPECT_EQ(store.find_robot_by_name("ur5-copy"), named);
  EXPECT_EQ(store.find_robot_by_name("cell 2"), named);
  EXPECT_EQ(store.find_robot_by_name("ur5"), named);
  EXPECT_EQ(store.find_robot_by_name("UR5-COPY"), std::nullopt);  // names are exact
  EXPECT_EQ(store.get_robot(first.id), named);
  EXPECT_EQ(store.find_robot_by_hash(first.content_hash), named);
  EXPECT_THAT(store.list_robots(), ElementsAre(named));
  // Deleting the robot frees every name: another content may then take one.
  EXPECT_TRUE(store.delete_robot(first.id));
  EXPECT_EQ(store.find_robot_by_name("ur5-copy"), std::nullopt);
  const RobotRecord other = store.put_robot(make_robot("ur5-copy", 2));
  EXPECT_EQ(other.name, "ur5-copy");
  EXPECT_TRUE(other.other_names.empty());
}

// Names are unique regardless of ASCII case across first and other names: a name another
// content has, as either, is refused naming that robot; its own name in another case too.
TEST_P(StorageRobots, OtherNamesClashLikeNames) {
  const auto opened = db_->open();
  Store& store = *opened;
  const RobotRecord arm = store.put_robot(make_robot("arm", 1));
  store.put_robot(make_robot("cell7", 1));
  const std::string id = std::to_string(arm.id);
  EXPECT_STORAGE_ERROR(store.put_robot(make_robot("cell7", 2)), ErrorKind::kAlreadyExists,
                       "put robot: robot name 'cell7' is already used by robot " + id +
                           " 'arm' with different content");
  EXPECT_STORAGE_ERROR(store.put_robot(make_robot("Cell7", 2)), ErrorKind::kAlreadyExists,
                       "put robot: robot name 'Cell7' differs only in letter case from 'cell7', "
                       "a name of robot " +
                           id + " 'arm'; names are unique regardless of case");
  EXPECT_STORAGE_ERROR(store.put_robot(make_robot("CELL7", 1)), ErrorKind::kAlreadyExists,
                       "put robot: robot name 'CELL7' differs only in letter case from 'cell7', "
                       "a name of robot " +
                           id + " 'arm'; names are unique regardless of case");
  EXPECT_STORAGE_ERROR(store.put_robot(make_robot("ARM", 1)), ErrorKind::kAlreadyExists,
                       "put robot: robot name 'ARM' differs only in letter case from robot " + id +
                           " 'arm'; names are unique regardless of case");
  // A second content cannot add the first one's name as its other name either.
  const RobotRecord second = store.put_robot(make_robot("second", 2));
  EXPECT_STORAGE_ERROR(store.put_robot(make_robot("Arm", 2)), ErrorKind::kAlreadyExists,
                       "put robot: robot name 'Arm' differs only in letter case from robot " + id +
                           " 'arm'; names are unique regardless of case");
  EXPECT_TRUE(store.get_robot(second.id)->other_names.empty());
  EXPECT_EQ(store.get_robot(arm.id)->other_names, std::vector<std::string>{"cell7"});
  EXPECT_EQ(store.list_robots().size(), 2u);
}

TEST_P(StorageRobots, NameClashWithDifferentContentIsRefused) {
  const auto opened = db_->open();
  Store& store = *opened;
  const RobotRecord first = store.put_robot(make_robot("ur5", 1));
  EXPECT_STORAGE_ERROR(store.put_robot(make_robot("ur5", 2)), ErrorKind::kAlreadyExists,
                       "put robot: robot name 'ur5' is already used by robot " +
                           std::to_string(first.id) + " with different content");
  EXPECT_EQ(store.list_robots().size(), 1u);
}

TEST_P(StorageRobots, NamesDifferingOnlyInAsciiLetterCaseClash) {
  const auto opened = db_->open();
  Store& store = *opened;
  const RobotRecord first = store.put_robot(make_robot("Arm", 1));
  EXPECT_STORAGE_ERROR(store.put_robot(make_robot("aRM", 2)), ErrorKind::kAlreadyExists,
                       "put robot: robot name 'aRM' differs only in letter case from robot " +
                           std::to_string(first.id) +
                           " 'Arm'; names are unique regardless of case");
  // Only A-Z fold: a non-ASCII letter in another case is another name.
  EXPECT_NO_THROW(store.put_robot(make_robot("\xc3\xa4rm", 3)));
  EXPECT_NO_THROW(store.put_robot(make_robot("\xc3\x84rm", 4)));
  EXPECT_EQ(store.list_robots().size(), 3u);
}

TEST_P(StorageRobots, InvalidRobotsAreRefused) {
  const auto opened = db_->open();
  Store& store = *opened;
  NewRobot robot = make_robot("");
  EXPECT_STORAGE_ERROR(store.put_robot(robot), ErrorKind::kInvalidArgument,
                       "put robot: name must not be empty");
  robot.name = "x";
  robot.urdf.clear();
  EXPECT_STORAGE_ERROR(store.put_robot(robot), ErrorKind::kInvalidArgument,
                       "put robot: urdf must not be empty");
}

TEST_P(StorageRobots, ListsInIdOrder) {
  const auto opened = db_->open();
  Store& store = *opened;
  const RobotRecord a = store.put_robot(make_robot("a", 1));
  const RobotRecord b = store.put_robot(make_robot("b", 2));
  const RobotRecord c = store.put_robot(make_robot("c", 3));
  EXPECT_THAT(store.list_robots(), ElementsAre(a, b, c));
}

TEST_P(StorageRobots, DeleteCascadesToMapsAndBlobs) {
  std::int64_t kept_map = 0;
  {
    const auto opened = db_->open();
    Store& store = *opened;
    const RobotRecord doomed = store.put_robot(make_robot("doomed", 1));
    const RobotRecord kept = store.put_robot(make_robot("kept", 2));
    store.put_map(make_map(doomed.id, "p1", 2, 100, 1));
    store.put_map(make_map(doomed.id, "p2", 2, 100, 2));
    kept_map = store.put_map(make_map(kept.id, "p1", 2, 100, 3)).id;

    EXPECT_TRUE(store.delete_robot(doomed.id));
    EXPECT_FALSE(store.delete_robot(doomed.id));
    EXPECT_EQ(store.get_robot(doomed.id), std::nullopt);
    EXPECT_THAT(store.list_maps(std::nullopt), ElementsAre(Field(&MapRecord::id, kept_map)));
    EXPECT_TRUE(store.list_maps(doomed.id).empty());
  }
  // No orphaned blobs remain: only the kept map's three blobs.
  EXPECT_EQ(db_->query_int("SELECT count(*) FROM map_blobs"), 3);
  EXPECT_EQ(
      db_->query_int("SELECT count(*) FROM map_blobs WHERE map_id <> " + std::to_string(kept_map)),
      0);
}

TEST_P(StorageRobots, IdsAreNotReusedAfterDelete) {
  const auto opened = db_->open();
  Store& store = *opened;
  const RobotRecord first = store.put_robot(make_robot("a", 1));
  ASSERT_TRUE(store.delete_robot(first.id));
  EXPECT_GT(store.put_robot(make_robot("a", 1)).id, first.id);
}

// What a replica's cache check asks: which of the ids it caches are still stored.
TEST_P(StorageRobots, ExistingIdsAreTheStoredOnesInTheOrderGiven) {
  const auto opened = db_->open();
  Store& store = *opened;
  const RobotRecord a = store.put_robot(make_robot("a", 1));
  const RobotRecord b = store.put_robot(make_robot("b", 2));
  const std::int64_t map_a = store.put_map(make_map(a.id, "p1", 2, 100, 1)).id;
  const std::int64_t map_b = store.put_map(make_map(b.id, "p1", 2, 100, 2)).id;
  ASSERT_TRUE(store.delete_robot(a.id));
  EXPECT_THAT(store.existing_robots({b.id, a.id, 999}), ElementsAre(b.id));
  EXPECT_THAT(store.existing_maps({999, map_b, map_a}), ElementsAre(map_b));
  EXPECT_TRUE(store.existing_robots({}).empty());
  EXPECT_TRUE(store.existing_maps({}).empty());
}

}  // namespace
}  // namespace safetymap::storage
