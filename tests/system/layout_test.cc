// The tree's rule for what may include what (CONTRIBUTING.md), checked on every source file: each room
// includes only itself and the rooms below it, nothing outside tools/ includes tools/, core/ has no source
// file at its top and no threads or sockets, and every project include names a file that exists.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace speechmesh::test {
namespace {

namespace fs = std::filesystem;

// Each room and the rooms it may include besides itself, read from tests/rooms.txt (the table
// CONTRIBUTING.md explains; the clang-format check reads the same file).
const std::map<std::string, std::set<std::string>>& Rules() {
  static const std::map<std::string, std::set<std::string>> rules = [] {
    std::ifstream in(fs::path(SPEECHMESH_SOURCE_DIR) / "tests" / "rooms.txt");
    if (!in) throw std::runtime_error("tests/rooms.txt: cannot open");
    std::vector<std::pair<std::string, std::vector<std::string>>> rows;
    std::string line;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      std::istringstream fields(line);
      std::string room, other;
      fields >> room;
      std::vector<std::string> allowed;
      while (fields >> other) allowed.push_back(other);
      rows.emplace_back(room, allowed);
    }
    std::set<std::string> anything;  // "*": every room but tests and bench
    for (const auto& [room, allowed] : rows) {
      if (room != "tests" && room != "bench") anything.insert(room);
    }
    std::map<std::string, std::set<std::string>> m;
    for (const auto& [room, allowed] : rows) {
      std::set<std::string>& to = m[room];
      for (const std::string& r : allowed) {
        if (r == "*") {
          to.insert(anything.begin(), anything.end());
        } else {
          to.insert(r);
        }
      }
    }
    return m;
  }();
  return rules;
}

// The room a repository path belongs to ("core/speech/mfcc.h" -> "core/speech"), or "" if none.
std::string RoomOf(const std::string& path) {
  std::string best;
  for (const auto& [room, allowed] : Rules()) {
    if (path.rfind(room + "/", 0) == 0 && room.size() > best.size()) best = room;
  }
  return best;
}

bool MayInclude(const std::string& from_room, const std::string& to_room) {
  if (from_room == to_room) return true;
  const auto it = Rules().find(from_room);
  return it != Rules().end() && it->second.count(to_room) > 0;
}

struct Include {
  std::string file;  // repository path of the including file
  int line = 0;
  std::string target;  // the quoted path
};

std::vector<std::string> SourceFiles() {
  std::vector<std::string> out;
  const fs::path root(SPEECHMESH_SOURCE_DIR);
  for (const auto& [room, allowed] : Rules()) {
    if (room.find('/') != std::string::npos) continue;  // core/* are walked through their own top rooms below
    for (const auto& e : fs::recursive_directory_iterator(root / room)) {
      const std::string ext = e.path().extension().string();
      if (e.is_regular_file() && (ext == ".h" || ext == ".cc"))
        out.push_back(fs::relative(e.path(), root).string());
    }
  }
  for (const auto& e : fs::recursive_directory_iterator(root / "core")) {
    const std::string ext = e.path().extension().string();
    if (e.is_regular_file() && (ext == ".h" || ext == ".cc"))
      out.push_back(fs::relative(e.path(), root).string());
  }
  std::sort(out.begin(), out.end());
  return out;
}

// The target of an #include line ("..." or <...>, by `open`), or "" when the line is no such include.
// (Parsed by hand: GCC 12 warns falsely inside std::regex under the sanitizers.)
std::string IncludeTarget(const std::string& line, char open) {
  std::size_t i = line.find_first_not_of(" \t");
  if (i == std::string::npos || line[i] != '#') return "";
  i = line.find_first_not_of(" \t", i + 1);
  if (i == std::string::npos || line.compare(i, 7, "include") != 0) return "";
  i = line.find_first_not_of(" \t", i + 7);
  if (i == std::string::npos || line[i] != open) return "";
  const std::size_t end = line.find(open == '"' ? '"' : '>', i + 1);
  return end == std::string::npos ? "" : line.substr(i + 1, end - i - 1);
}

std::vector<Include> ProjectIncludes(const std::string& file) {
  std::ifstream in(fs::path(SPEECHMESH_SOURCE_DIR) / file);
  std::vector<Include> out;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    const std::string target = IncludeTarget(line, '"');
    if (!target.empty()) out.push_back({file, n, target});
  }
  return out;
}

TEST(Layout, TheRuleTableSaysWhatMayIncludeWhat) {
  // The classifier and the table, on hand-picked cases, so that the tree test below can fail.
  EXPECT_EQ(RoomOf("core/speech/mfcc.h"), "core/speech");
  EXPECT_EQ(RoomOf("core/mfcc.h"), "");  // a file at core/'s top belongs to no room
  EXPECT_EQ(RoomOf("tools/cli/commands.h"), "tools");
  EXPECT_EQ(RoomOf("tests/fuzz/fuzz_mesh.cc"), "tests");
  EXPECT_TRUE(MayInclude("core/model", "core/speech"));
  EXPECT_FALSE(MayInclude("core/speech", "core/model"));  // upwards
  EXPECT_FALSE(MayInclude("core/face", "demo"));          // the product's core never needs the demo
  EXPECT_FALSE(MayInclude("daemon", "tools"));
  EXPECT_FALSE(MayInclude("clients", "tools"));
  EXPECT_FALSE(MayInclude("protocol", "core/speech"));
  EXPECT_TRUE(MayInclude("tools", "clients"));
  EXPECT_TRUE(MayInclude("proxy", "daemon"));
  EXPECT_FALSE(MayInclude("daemon", "proxy"));
  EXPECT_TRUE(MayInclude("bench", "tests"));  // the tests' support helpers
  EXPECT_FALSE(MayInclude("tools", "tests"));
  EXPECT_EQ(IncludeTarget("#include \"core/base/error.h\"", '"'), "core/base/error.h");
  EXPECT_EQ(IncludeTarget("  #  include <thread>  // pool", '<'), "thread");
  EXPECT_EQ(IncludeTarget("// #include \"tools/x.h\"", '"'), "");
  EXPECT_EQ(IncludeTarget("#include <thread>", '"'), "");
}

TEST(Layout, EveryIncludeRunsDownwardsAndNamesAFileThatExists) {
  const std::vector<std::string> files = SourceFiles();
  ASSERT_GT(files.size(), 100u);
  int checked = 0;
  for (const std::string& file : files) {
    const std::string from = RoomOf(file);
    EXPECT_FALSE(from.empty()) << file << ": not in any room (core/ has no source file at its top)";
    for (const Include& inc : ProjectIncludes(file)) {
      if (inc.target.find('/') == std::string::npos) {
        ADD_FAILURE() << file << ":" << inc.line << ": include \"" << inc.target
                      << "\" is relative; includes are rooted at the repository";
        continue;
      }
      EXPECT_TRUE(fs::exists(fs::path(SPEECHMESH_SOURCE_DIR) / inc.target))
          << file << ":" << inc.line << ": \"" << inc.target << "\" does not exist";
      const std::string to = RoomOf(inc.target);
      EXPECT_FALSE(to.empty()) << file << ":" << inc.line << ": \"" << inc.target << "\" is in no room";
      EXPECT_TRUE(MayInclude(from, to)) << file << ":" << inc.line << ": " << from << " may not include "
                                        << to << " (\"" << inc.target << "\")";
      ++checked;
    }
  }
  EXPECT_GT(checked, 300);
}

TEST(Layout, CoreStartsNoThreadsAndOpensNoSockets) {
  static const std::set<std::string> forbidden = {"thread",     "mutex", "shared_mutex", "condition_variable",
                                                  "future",     "zmq.h", "zmq.hpp",      "sys/socket.h",
                                                  "portaudio.h"};
  int files = 0;
  for (const std::string& file : SourceFiles()) {
    if (file.rfind("core/", 0) != 0) continue;
    ++files;
    std::ifstream in(fs::path(SPEECHMESH_SOURCE_DIR) / file);
    std::string line;
    for (int n = 1; std::getline(in, line); ++n) {
      const std::string target = IncludeTarget(line, '<');
      EXPECT_FALSE(forbidden.count(target) > 0 || target.rfind("spdlog/", 0) == 0)
          << file << ":" << n << ": " << line;
    }
  }
  EXPECT_GT(files, 40);
}

}  // namespace
}  // namespace speechmesh::test
