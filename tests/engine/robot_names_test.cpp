// The robot name grammar, message escaping and bounding, and NOT_FOUND suggestions
// (engine/names.hpp), and the check of names stored before the grammar.
#include <gmock/gmock.h>

#include <unistd.h>
#include <filesystem>
#include <fstream>

#include "core/common/error.hpp"
#include "engine/names.hpp"
#include "engine/service.hpp"
#include "storage/sqlite/database.hpp"
#include "storage/sqlite/sqlite_store.hpp"

namespace safetymap::engine {
namespace {

using ::testing::ElementsAre;
using ::testing::EndsWith;
using ::testing::IsEmpty;

TEST(RobotNames, QuotedEscapesWhatCouldCutOrForgeText) {
  EXPECT_EQ(quoted_text("panda"), "'panda'");
  EXPECT_EQ(quoted_text(std::string("a\0b", 3)), "'a\\u{0000}b'");
  EXPECT_EQ(quoted_text("a\nb\tc\rd"), "'a\\nb\\tc\\rd'");
  EXPECT_EQ(quoted_text("it's a\\b"), "'it\\'s a\\\\b'");
  EXPECT_EQ(quoted_text("x\xE2\x80\xAEy"), "'x\\u{202E}y'");
  EXPECT_EQ(quoted_text("\xF0\x9F\xA4\x96 \xC3\xA9"),
            "'\xF0\x9F\xA4\x96 \xC3\xA9'");                              // printable UTF-8 as is
  EXPECT_EQ(quoted_text("\xED\xA0\x80"), "'\\xED\\xA0\\x80'");           // a surrogate
  EXPECT_EQ(quoted_text("\xF4\x90\x80\x80"), "'\\xF4\\x90\\x80\\x80'");  // above U+10FFFF
}

TEST(RobotNames, BoundedMessageCutsAtACharacterBoundary) {
  EXPECT_EQ(bounded_message("short\n", 64), "short\\n");
  EXPECT_EQ(bounded_message("a\\nb", 64), "a\\nb");  // backslashes stay: already escaped text
  std::string text;
  for (int i = 0; i < 100; ++i) text += "\xC3\xA9";  // 200 bytes of 2-byte characters
  const std::string cut = bounded_message("x" + text, 101);
  EXPECT_LE(cut.size(), 101u);
  EXPECT_THAT(cut, EndsWith(" bytes cut)"));
  const std::string kept = cut.substr(0, cut.find("... ("));
  EXPECT_EQ(kept.size() % 2, 1u);  // "x" and whole characters only
  EXPECT_EQ(bounded_message(text, 200), text);
}

TEST(RobotNames, Grammar) {
  EXPECT_EQ(robot_name_problem("ur5e", 256), "");
  EXPECT_EQ(robot_name_problem("bras \xC3\xA9l\xC3\xA8ve", 256), "");
  EXPECT_EQ(robot_name_problem("", 256), "name: a robot needs a name");
  EXPECT_EQ(robot_name_problem("abcdef", 5), "name 'abcdef': 6 bytes, more than the limit 5");
  EXPECT_EQ(robot_name_problem("\xE3\x80\x80"
                               "arm",
                               256),
            "name '\xE3\x80\x80"
            "arm': starts with whitespace");
  EXPECT_EQ(robot_name_problem("a\x7F", 256),
            "name 'a\\u{007F}': contains the control character U+007F (byte 1)");
  EXPECT_EQ(robot_name_problem("a\xEF\xBB\xBF", 256),
            "name 'a\\u{FEFF}': contains the invisible format or bidirectional character U+FEFF "
            "(byte 1)");
  EXPECT_EQ(robot_name_problem("a\xE2\x80", 256), "name 'a\\xE2\\x80': not valid UTF-8 (byte 1)");
  EXPECT_THROW(check_robot_name("a\nb", 256), InvalidInput);
}

TEST(RobotNames, CloseNamesRanksCaseThenEditsThenPrefixesAndStopsAtCount) {
  const std::vector<std::string> known = {"panda", "Panda_left", "puma560",
                                          "ur5e",  "PANDA",      "pand"};
  EXPECT_THAT(close_names("panda", known, 3), ElementsAre("PANDA", "pand", "Panda_left"));
  EXPECT_THAT(close_names("pnada", known, 3), ElementsAre("panda", "PANDA"));  // a swap is one edit
  EXPECT_THAT(close_names("puma56", known, 3), ElementsAre("puma560"));
  EXPECT_THAT(close_names("kuka", known, 3), IsEmpty());
  EXPECT_THAT(close_names("ur", known, 3), ElementsAre("ur5e"));  // a prefix, no edits for 2 bytes
  EXPECT_THAT(close_names("panda", known, 1), ElementsAre("PANDA"));
}

TEST(RobotNames, StoredNamesThatBreakTheGrammarAreReportedNotChanged) {
  storage::SqliteStore store(":memory:");
  std::ifstream file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf");
  const std::string urdf{std::istreambuf_iterator<char>(file), {}};
  storage::NewRobot row;
  row.urdf = urdf;
  row.overrides_json = "{}";
  row.name = "old\narm";  // as a build before the grammar stored it
  const std::int64_t bad = store.put_robot(row).id;
  row.name = "good";
  row.urdf = urdf + "\n";  // other content
  store.put_robot(row);
  ServiceLimits limits;
  limits.max_name_bytes = 4;
  Service service(store, limits);
  const std::vector<Service::NameIssue> issues = service.stored_name_issues();
  ASSERT_EQ(issues.size(), 1u);
  EXPECT_EQ(issues[0].robot_id, bad);
  EXPECT_EQ(issues[0].name, "old\narm");
  EXPECT_EQ(issues[0].problem, "name 'old\\narm': 7 bytes, more than the limit 4");
  EXPECT_EQ(service.robot(bad).record.name, "old\narm");
  EXPECT_EQ(service.robot("old\narm").record.id, bad);
}

TEST(RobotNames, StoredNamesThatDifferOnlyInCaseAreReportedOnTheLaterRobot) {
  const std::string path = ::testing::TempDir() + "case_names_" + std::to_string(getpid()) + ".db";
  std::filesystem::remove(path);
  std::int64_t first = 0;
  {
    storage::SqliteStore store(path);
    storage::NewRobot row;
    row.name = "Arm";
    row.urdf = "<robot name='a'/>";  // never loaded here
    first = store.put_robot(row).id;
  }
  {
    // An older build compared names byte-wise: write the case variant as it could have.
    storage::Database db(path, SQLITE_OPEN_READWRITE);
    db.execute(
        "INSERT INTO robots(name, urdf, content_hash, base_link, tip_link, overrides_json) "
        "VALUES('arm', '<robot name=''b''/>', 'other-hash', '', '', '{}')",
        "insert case variant");
  }
  storage::SqliteStore store(path);
  const std::vector<Service::NameIssue> issues = Service(store).stored_name_issues();
  ASSERT_EQ(issues.size(), 1u);
  EXPECT_EQ(issues[0].name, "arm");
  EXPECT_EQ(issues[0].problem, "name 'arm': differs only in letter case from robot " +
                                   std::to_string(first) + " 'Arm'");
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace safetymap::engine
