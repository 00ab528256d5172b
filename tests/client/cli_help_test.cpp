// --help and --version through the real binary: every command and subcommand prints its flags
// on stdout and exits 0; the version is the one of project(safetymap VERSION ...).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>

#include "core/common/version.hpp"
#include "tests/support/cli_run.hpp"

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
using ::testing::StartsWith;

struct Expected {
  std::string command;                   // what follows `safetymap`
  std::vector<std::string> flags;        // some flags its help must list
  std::vector<std::string> absent = {};  // flags that mean nothing there
};

const std::vector<Expected>& every_command() {
  static const std::vector<Expected> list = {
      {"local inspect", {"--urdf", "--robot", "--q", "--point", "--u", "--json"}},
      {"local query", {"--urdf", "--u", "--axis", "--method", "--payload-mass", "--poi"}},
      {"local build-map",
       {"--db", "--name", "--samples", "--seed", "--refine", "--csv", "--json", "--threads"},
       {"--q", "--q-file"}},
      {"local payload-map", {"--db", "--map", "--payload-mass", "--velocities", "--json"}},
      {"local plot", {"--db", "--map", "--out", "--grid", "--figure"}},
      {"local map", {"--db", "--map", "--view", "--statistic", "--axis", "--layer", "--extreme"}},
      {"local minimize-mass", {"--robot", "--u", "--position-tol", "--orientation-tol"}},
      {"local check-trajectory",
       {"--urdf", "--trajectory", "--region", "--json", "--csv"},
       {"--q", "--q-file"}},
      {"local samples", {"--db", "--map", "--csv", "--json", "--out"}, {"--urdf"}},
      {"local regions", {"--json", "--csv"}, {"--server"}},
      {"local migrate", {"--from", "--to", "--from-password-file", "--to-password-file"}},
      {"migrate", {"--from", "--to", "--from-password-file", "--to-password-file"}},
      {"robots", {"--robot", "--json", "--csv", "--server"}},
      {"register", {"--urdf", "--name", "--armature-file", "--server"}},
      {"delete", {"--robot", "--server"}},
      {"build-map", {"--robot", "--samples", "--seed", "--no-progress", "--server"}},
      {"map",
       {"--map", "--robot", "--cuboid", "--region", "--csv", "--server", "--view", "--layer"}},
      {"payload", {"--map", "--payload-mass", "--poi", "--velocities", "--server"}},
      {"query", {"--robot", "--q", "--u", "--region", "--server"}},
      {"samples", {"--map", "--robot", "--out", "--samples-per-block", "--server"}},
      {"check-trajectory", {"--robot", "--trajectory", "--json", "--csv", "--server"}, {"--q"}},
      {"regions", {"--json", "--csv", "--server"}},
      {"health", {"--service", "--server"}},
      {"plot", {"--map", "--cuboid", "--out", "--server"}},
  };
  return list;
}

TEST(CliHelp, EveryCommandPrintsItsFlagsAndExitsZero) {
  for (const Expected& e : every_command()) {
    for (const std::string& args : {e.command + " --help", e.command + " --samples 5 --help"}) {
      if (args.find("--samples") != std::string::npos && e.command != "local build-map") continue;
      const CliRun r = run_cli(args);
      EXPECT_EQ(r.status, 0) << args << ": " << r.err;
      EXPECT_EQ(r.err, "") << args;
      EXPECT_THAT(r.out, StartsWith("usage: safetymap " + e.command + " [flags]\n")) << args;
      for (const std::string& flag : e.flags) {
        const bool listed = r.out.find("\n  " + flag + " ") != std::string::npos ||
                            r.out.find("\n  " + flag + "\n") != std::string::npos;
        EXPECT_TRUE(listed) << args << " does not list " << flag << ":\n" << r.out;
      }
      for (const std::string& flag : e.absent) {
        EXPECT_THAT(r.out, Not(HasSubstr("\n  " + flag + " "))) << args << " lists " << flag;
      }
      // Each flag once.
      std::istringstream lines(r.out);
      std::map<std::string, int> times;
      for (std::string line; std::getline(lines, line);) {
        if (line.starts_with("  --")) ++times[line.substr(2, line.find(' ', 2) - 2)];
      }
      for (const auto& [flag, count] : times) EXPECT_EQ(count, 1) << args << " lists " << flag;
      EXPECT_THAT(r.out, HasSubstr("  --help\n")) << args;
    }
  }
}

TEST(CliHelp, TopLevelAndLocalHelpListEveryCommandOnStdout) {
  for (const char* args : {"--help", "help"}) {
    const CliRun r = run_cli(args);
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(r.err, "");
    EXPECT_THAT(r.out, StartsWith("usage: safetymap <command> [flags]"));
    for (const Expected& e : every_command()) {
      const std::string name = e.command.substr(e.command.rfind(' ') + 1);
      EXPECT_THAT(r.out, HasSubstr("\n  " + name + " ")) << name;
    }
  }
  CliRun r = run_cli("local --help");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_THAT(r.out, StartsWith("usage: safetymap local <command> [flags]"));
  EXPECT_THAT(r.out, HasSubstr("\n  minimize-mass "));
  // Without a command, or with an unknown one: the usage on stderr, exit 2.
  r = run_cli("");
  EXPECT_EQ(r.status, 2);
  EXPECT_EQ(r.out, "");
  EXPECT_THAT(r.err, StartsWith("usage: safetymap <command> [flags]"));
  r = run_cli("frobnicate");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("safetymap: unknown command 'frobnicate'"));
  r = run_cli("local frobnicate");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("safetymap local: unknown command 'frobnicate'"));
}

// The names of the usage's section that starts after the line `from` and ends at `to`.
std::vector<std::string> listed_between(const std::string& usage, const std::string& from,
                                        const std::string& to) {
  std::vector<std::string> names;
  std::istringstream lines(usage.substr(usage.find(from) + from.size()));
  for (std::string line; std::getline(lines, line) && !line.starts_with(to);) {
    if (line.starts_with("  ")) names.push_back(line.substr(2, line.find(' ', 2) - 2));
  }
  return names;
}

// The usage and the dispatch come from one command table: every command that `safetymap --help`
// lists runs under its own group (its --help names it so), a local one is no top-level command
// (but migrate, which needs no server), and the listed commands are those every_command() knows.
TEST(CliHelp, EveryListedCommandIsDispatchedInItsGroup) {
  const std::string usage = run_cli("--help").out;
  const std::vector<std::string> local =
      listed_between(usage, "no server\n", "remote commands: call a safetymapd server");
  const std::vector<std::string> remote =
      listed_between(usage, "call a safetymapd server\n", "  remote commands take");
  EXPECT_EQ(local.size(), 11u) << usage;
  EXPECT_EQ(remote.size(), 12u) << usage;
  std::vector<std::string> listed;
  for (const std::string& name : local) {
    listed.push_back("local " + name);
    const CliRun help = run_cli("local " + name + " --help");
    EXPECT_EQ(help.status, 0) << name << ": " << help.err;
    EXPECT_THAT(help.out, StartsWith("usage: safetymap local " + name + " [flags]\n"));
    if (name == "migrate") {
      listed.push_back(name);
      continue;
    }
    const bool also_remote = std::find(remote.begin(), remote.end(), name) != remote.end();
    if (also_remote) continue;
    const CliRun top = run_cli(name + " --help");
    EXPECT_EQ(top.status, 2) << name;
    EXPECT_THAT(top.err, HasSubstr("safetymap: unknown command '" + name + "'"));
  }
  for (const std::string& name : remote) {
    listed.push_back(name);
    const CliRun help = run_cli(name + " --help");
    EXPECT_EQ(help.status, 0) << name << ": " << help.err;
    EXPECT_THAT(help.out, StartsWith("usage: safetymap " + name + " [flags]\n"));
    EXPECT_THAT(help.out, HasSubstr("\n  --server VALUE\n")) << name;
  }
  std::vector<std::string> known;
  for (const Expected& e : every_command()) known.push_back(e.command);
  std::sort(listed.begin(), listed.end());
  std::sort(known.begin(), known.end());
  EXPECT_EQ(listed, known);
}

TEST(CliHelp, VersionIsTheProjectVersion) {
  std::ifstream file(std::string(SAFETYMAP_SOURCE_DIR) + "/CMakeLists.txt");
  std::stringstream text;
  text << file.rdbuf();
  std::smatch match;
  const std::string cmake = text.str();
  ASSERT_TRUE(std::regex_search(cmake, match, std::regex(R"(project\(safetymap VERSION (\S+))")));
  EXPECT_EQ(std::string(kVersion), match[1].str());
  const CliRun r = run_cli("--version");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, "safetymap " + match[1].str() + "\n");
}

}  // namespace
}  // namespace safetymap::testing
