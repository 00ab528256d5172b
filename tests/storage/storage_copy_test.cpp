// copy_store (`safetymap migrate`) between two in-memory stores: robots by content, maps by
// parameters with every blob and refined extreme, checksums compared; a second copy is a no-op
// and a target map of the same parameters with other data is refused, naming the map.
#include "storage/store_copy.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "storage/sqlite/sqlite_store.hpp"

namespace safetymap::storage {
namespace {

using ::testing::HasSubstr;

NewRobot robot(const std::string& name) {
  return {name, "<robot name='r'/>", "base", "tip", "{}"};
}

NewMap map_of(std::int64_t robot_id, const std::string& samples) {
  NewMap m;
  m.robot_id = robot_id;
  m.params_json = "{\"samples\": 2}";
  m.params_hash = "p1";
  m.sample_count = 2;
  m.blobs = {{kParamsBlob, 0, "params"}, {kSamplesBlob, 0, samples}, {kSamplesBlob, 1, "more"}};
  RefinedExtremeRow row;
  row.figure = "mass_max";
  row.q = {0.1, 0.2};
  m.refined = {row};
  m.figures = "figures of " + samples;  // a version-5 row, and columns
  m.figure_columns = {{"cuboids", "c"}, {"reflected_mass.min.0", samples}};
  return m;
}

// A robot's other names travel with it; a target that has the content under another name keeps
// its name and gains the source's names.
TEST(StoreCopy, CopiesOtherNames) {
  SqliteStore from(":memory:"), to(":memory:");
  from.put_robot(robot("arm"));
  from.put_robot(robot("cell7"));
  from.put_robot(robot("cell8"));
  to.put_robot(robot("target_arm"));
  std::vector<std::string> lines;
  copy_store(from, to, [&](const std::string& line) { lines.push_back(line); });
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(lines[0], "robot 'arm': present as 'target_arm' (id 1), also named 'cell7', 'cell8'");
  const auto copied = to.find_robot_by_name("cell8");
  ASSERT_TRUE(copied.has_value());
  EXPECT_EQ(copied->name, "target_arm");
  EXPECT_EQ(copied->other_names, (std::vector<std::string>{"arm", "cell7", "cell8"}));
  EXPECT_EQ(to.list_robots().size(), 1u);
}

TEST(StoreCopy, CopiesOnceAndComparesChecksums) {
  SqliteStore from(":memory:"), to(":memory:");
  const RobotRecord r = from.put_robot(robot("arm"));
  const MapRecord m = from.put_map(map_of(r.id, std::string("abc\0def", 7)));
  std::vector<std::string> lines;
  const auto log = [&](const std::string& line) { lines.push_back(line); };

  StoreCopyReport report = copy_store(from, to, log);
  EXPECT_EQ(report.robots_copied, 1);
  EXPECT_EQ(report.maps_copied, 1);
  const auto copied = to.find_robot_by_hash(r.content_hash);
  ASSERT_TRUE(copied.has_value());
  const auto there = to.find_map(copied->id, "p1");
  ASSERT_TRUE(there.has_value());
  EXPECT_EQ(there->checksum, m.checksum);
  EXPECT_EQ(to.read_blobs(there->id, kSamplesBlob), from.read_blobs(m.id, kSamplesBlob));
  ASSERT_EQ(to.read_refined(there->id).size(), 1u);
  EXPECT_EQ(to.read_refined(there->id)[0].q, (std::vector<double>{0.1, 0.2}));
  EXPECT_EQ(to.read_figures(there->id), from.read_figures(m.id));
  EXPECT_TRUE(to.read_figures(there->id).has_value());
  EXPECT_EQ(to.read_figure_columns(there->id, {}), from.read_figure_columns(m.id, {}));
  EXPECT_EQ(to.read_figure_columns(there->id, {}).size(), 2u);
  EXPECT_THAT(lines.back(), HasSubstr("map 1 of robot 'arm' (2 samples): copied as map 1"));

  report = copy_store(from, to, log);
  EXPECT_EQ(report.robots_present, 1);
  EXPECT_EQ(report.maps_present, 1);
  EXPECT_EQ(report.maps_copied, 0);

  // A target whose map of the same parameters holds other samples: refused, nothing changed.
  SqliteStore other(":memory:");
  const RobotRecord o = other.put_robot(robot("arm"));
  const MapRecord different = other.put_map(map_of(o.id, "xyz"));
  try {
    copy_store(from, other, log);
    ADD_FAILURE() << "no error";
  } catch (const StorageError& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kCorrupt);
    EXPECT_THAT(e.what(), HasSubstr("map 1 of robot 'arm' (2 samples): the target's map of the "
                                    "same parameters has checksum " +
                                    different.checksum + ", the source's " + m.checksum));
  }
  EXPECT_EQ(other.read_blobs(different.id, kSamplesBlob)[0].data, "xyz");
}

}  // namespace
}  // namespace safetymap::storage
