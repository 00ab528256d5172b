// The test-only write hook (StoreOptions::test_after_write): called after every changing
// statement, inside its transaction, so a failure there rolls the whole write back. On every
// backend.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <stdexcept>

#include "backends.hpp"

namespace safetymap::storage {
namespace {

using test::make_map;
using test::make_robot;
using ::testing::ElementsAre;
using ::testing::IsEmpty;

class StorageWriteHook : public test::BackendTest {
 protected:
  StorageWriteHook() {
    options_.test_after_write = [this](std::string_view step) {
      steps_.emplace_back(step);
      if (steps_.size() == fail_at_) throw std::runtime_error("injected failure");
    };
  }

  StoreOptions options_;
  std::vector<std::string> steps_;
  std::size_t fail_at_ = 0;  // 0: never
};

SAFETYMAP_ON_EVERY_BACKEND(StorageWriteHook);

TEST_P(StorageWriteHook, NamesEveryChangingStatementInOrder) {
  const auto opened = db_->open(options_);
  Store& store = *opened;
  EXPECT_NO_THROW(store.check_writable("put map"));
  const RobotRecord robot = store.put_robot(make_robot("arm"));
  const MapRecord map = store.put_map(make_map(robot.id, "p", 2, 100, 1));
  EXPECT_TRUE(store.delete_map(map.id));
  EXPECT_TRUE(store.delete_robot(robot.id));
  EXPECT_THAT(steps_,
              ElementsAre("insert robot", "insert map", "insert map blob", "insert map blob",
                          "insert map blob", "delete map", "delete robot"));
  // Nothing to write, no call: the same content again, and a stored map again, are reads.
  const RobotRecord again = store.put_robot(make_robot("arm"));
  const NewMap other = make_map(again.id, "q", 1, 10, 2);
  store.put_map(other);
  steps_.clear();
  EXPECT_EQ(store.put_robot(make_robot("arm")), again);
  store.put_map(other);
  EXPECT_THAT(steps_, IsEmpty());
}

TEST_P(StorageWriteHook, AFailureAfterAnyStatementRollsTheWriteBack) {
  for (fail_at_ = 1; fail_at_ <= 4; ++fail_at_) {
    SCOPED_TRACE("fail at " + std::to_string(fail_at_));
    const auto db = test::make_database(GetParam());
    steps_.clear();
    const auto opened = db->open(options_);
    Store& store = *opened;
    // Writes 1 (robot), 2 (map row), 3 and 4 (its two blobs).
    try {
      const RobotRecord robot = store.put_robot(make_robot("arm"));
      store.put_map(make_map(robot.id, "p", 1, 100, 1));
      FAIL() << "no failure";
    } catch (const std::runtime_error& e) {
      EXPECT_STREQ(e.what(), "injected failure");
    }
    EXPECT_EQ(store.list_robots().size(), fail_at_ == 1 ? 0u : 1u);
    EXPECT_THAT(store.list_maps(std::nullopt), IsEmpty());
    EXPECT_EQ(db->query_int("SELECT count(*) FROM map_blobs"), 0);
  }
}

}  // namespace
}  // namespace safetymap::storage
